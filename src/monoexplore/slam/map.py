"""The PTAM map (thesis §3.1.1): keyframes with their poses and observations, and map points
stored as arrays (structure of arrays) so tracking can project all of them at once.

Thread safety: only the mapping side changes the map's structure; every change happens under
``SlamMap.lock`` and replaces arrays instead of writing into them, so a reader that copied a
reference (``tracking_view``) keeps a consistent picture. The tracker only bumps the per-point
found/attempted counters (``record_tracking``), which culling reads.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from monoexplore.geometry.transforms import invert_T as invert
from monoexplore.slam.features import Corners
from monoexplore.slam.pyramid import Mosaic
from monoexplore.slam.se3 import camera_centre
from monoexplore.slam.types import MapSnapshot


@dataclass
class KeyFrame:
    id: int
    stamp_ns: int
    T_cw: np.ndarray  # world -> camera; replaced (never written into) by bundle adjustment
    levels: tuple[np.ndarray, ...]  # undistorted uint8 pyramid
    mosaic: Mosaic  # the same levels as one uint8 image (template sampling)
    sbi: np.ndarray  # small blurry image for relocalisation
    obs_pid: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    obs_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    obs_level: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    corners: Corners | None = None  # new-point candidates (spread); filled by the mapper
    descriptors: np.ndarray | None = None
    targets: Corners | None = None  # every FAST corner: what epipolar search compares with
    target_descriptors: np.ndarray | None = None
    mean_depth: float = 1.0

    @property
    def centre(self) -> np.ndarray:
        return camera_centre(self.T_cw)

    @property
    def axis(self) -> np.ndarray:
        return self.T_cw[2, :3].copy()

    def add_observations(self, pid: np.ndarray, px: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Append observations of points not yet observed here; returns the mask of new ones."""
        new = ~np.isin(pid, self.obs_pid) & _first_occurrence(pid)
        self.obs_pid = np.concatenate([self.obs_pid, pid[new]])
        self.obs_px = np.concatenate([self.obs_px, px[new]])
        self.obs_level = np.concatenate([self.obs_level, level[new]])
        return new

    def keep_observations(self, keep: np.ndarray) -> None:
        self.obs_pid, self.obs_px, self.obs_level = (
            self.obs_pid[keep], self.obs_px[keep], self.obs_level[keep],
        )


def _first_occurrence(a: np.ndarray) -> np.ndarray:
    mask = np.zeros(len(a), bool)
    mask[np.unique(a, return_index=True)[1]] = True
    return mask


_POINT_FIELDS = {
    "xyz": ((3,), np.float64),
    "alive": ((), bool),
    "source_kf": ((), np.int64),
    "source_px": ((2,), np.float64),
    "source_level": ((), np.int64),
    "n_obs": ((), np.int64),
    "n_found": ((), np.int64),
    "n_attempted": ((), np.int64),
}


class PointStore:
    """Map points as growable arrays indexed by point id (ids are never reused)."""

    def __init__(self, capacity: int = 1024) -> None:
        self.n = 0
        self.arrays = {k: np.zeros((capacity, *s), d) for k, (s, d) in _POINT_FIELDS.items()}

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays")
        if arrays is not None and name in arrays:
            return arrays[name][: self.n]
        raise AttributeError(name)

    def append(self, xyz: np.ndarray, source_kf: int, source_px: np.ndarray,
               source_level: np.ndarray) -> np.ndarray:
        k = len(xyz)
        cap = len(self.arrays["alive"])
        if self.n + k > cap:
            new_cap = max(2 * cap, self.n + k)
            self.arrays = {
                name: np.concatenate([a, np.zeros((new_cap - cap, *a.shape[1:]), a.dtype)])
                for name, a in self.arrays.items()
            }
        sl = slice(self.n, self.n + k)
        a = self.arrays
        a["xyz"][sl], a["alive"][sl], a["source_kf"][sl] = xyz, True, source_kf
        a["source_px"][sl], a["source_level"][sl] = source_px, source_level
        a["n_obs"][sl] = a["n_found"][sl] = a["n_attempted"][sl] = 0
        self.n += k
        return np.arange(sl.start, sl.stop)


@dataclass(frozen=True)
class TrackingView:
    """An immutable copy of what the tracker needs, taken under the lock."""

    version: int
    ids: np.ndarray
    xyz: np.ndarray
    source_kf: np.ndarray
    source_px: np.ndarray
    source_level: np.ndarray
    keyframes: dict[int, KeyFrame]  # references; their arrays are never written into
    kf_poses: dict[int, np.ndarray]  # T_cw at the time of the copy
    src_R: np.ndarray  # (N, 3, 3) rotation world -> source keyframe
    src_C: np.ndarray  # (N, 3) source keyframe centre
    src_P: np.ndarray  # (N, 3) the point in its source keyframe's frame

    def subset(self, mask: np.ndarray) -> TrackingView:
        return TrackingView(self.version, self.ids[mask], self.xyz[mask], self.source_kf[mask],
                            self.source_px[mask], self.source_level[mask], self.keyframes,
                            self.kf_poses, self.src_R[mask], self.src_C[mask], self.src_P[mask])


def source_geometry(xyz: np.ndarray, source_kf: np.ndarray, kf_poses: dict[int, np.ndarray]):
    """Per point: its source keyframe's rotation and centre, and the point in that frame."""
    if len(xyz) == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3))
    kids = np.array(sorted(kf_poses))
    T = np.array([kf_poses[int(k)] for k in kids])
    j = np.searchsorted(kids, source_kf)
    R, t = T[j, :3, :3], T[j, :3, 3]
    P = np.einsum("nij,nj->ni", R, xyz) + t
    C = -np.einsum("nji,nj->ni", R, t)
    return R, C, P


class SlamMap:
    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.keyframes: dict[int, KeyFrame] = {}
        self.points = PointStore()
        self.version = 0
        self._next_kf = 0

    # --- structure (mapping side) ---
    def new_keyframe_id(self) -> int:
        with self.lock:
            self._next_kf += 1
            return self._next_kf - 1

    def add_keyframe(self, kf: KeyFrame) -> None:
        """Insert a keyframe; observations of points culled meanwhile are dropped."""
        with self.lock:
            kf.keep_observations(self.points.arrays["alive"][kf.obs_pid])
            self.keyframes[kf.id] = kf
            self._count_obs(kf.obs_pid, +1)
            self.version += 1

    def add_points(self, xyz: np.ndarray, source_kf: int, source_px: np.ndarray,
                   source_level: np.ndarray) -> np.ndarray:
        with self.lock:
            ids = self.points.append(xyz, source_kf, source_px, source_level)
            self.version += 1
            return ids

    def add_observations(self, kf_id: int, pid: np.ndarray, px: np.ndarray,
                         level: np.ndarray) -> int:
        with self.lock:
            new = self.keyframes[kf_id].add_observations(pid, px, level)
            self._count_obs(pid[new], +1)
            self.version += 1
            return int(new.sum())

    def remove_observations(self, kf_id: int, pid: np.ndarray) -> None:
        with self.lock:
            kf = self.keyframes[kf_id]
            drop = np.isin(kf.obs_pid, pid)
            self._count_obs(kf.obs_pid[drop], -1)
            kf.keep_observations(~drop)
            self.version += 1

    def remove_points(self, pid: np.ndarray) -> None:
        if len(pid) == 0:
            return
        with self.lock:
            self.points.arrays["alive"][pid] = False
            for kf in self.keyframes.values():
                keep = ~np.isin(kf.obs_pid, pid)
                if not keep.all():
                    kf.keep_observations(keep)
            self.points.arrays["n_obs"][pid] = 0
            self.version += 1

    def update_geometry(self, poses: dict[int, np.ndarray], pid: np.ndarray,
                        xyz: np.ndarray) -> None:
        """Write back a bundle adjustment: new keyframe poses and point positions."""
        with self.lock:
            for kid, T in poses.items():
                if kid in self.keyframes:
                    self.keyframes[kid].T_cw = T.copy()
            xyz_all = self.points.arrays["xyz"].copy()
            xyz_all[pid] = xyz
            self.points.arrays["xyz"] = xyz_all
            self.version += 1

    def _count_obs(self, pid: np.ndarray, sign: int) -> None:
        np.add.at(self.points.arrays["n_obs"], pid, sign)

    # --- tracking side ---
    def record_tracking(self, attempted: np.ndarray, found: np.ndarray) -> None:
        """Count the tracker's attempts and successes per point (ids unique per frame)."""
        with self.lock:
            self.points.arrays["n_attempted"][attempted] += 1
            self.points.arrays["n_found"][found] += 1

    def tracking_view(self, ids: np.ndarray | None = None) -> TrackingView:
        """What the tracker needs of the live points (or of the live ones among ``ids``)."""
        with self.lock:
            p = self.points
            if ids is None:
                ids = np.flatnonzero(p.alive)
            else:
                ids = np.unique(np.asarray(ids, np.int64))
                ids = ids[(ids >= 0) & (ids < p.n)]
                ids = ids[p.alive[ids]]
            poses = {k: kf.T_cw for k, kf in self.keyframes.items()}
            xyz, src = p.xyz[ids].copy(), p.source_kf[ids].copy()
            return TrackingView(
                self.version, ids, xyz, src, p.source_px[ids].copy(), p.source_level[ids].copy(),
                dict(self.keyframes), poses, *source_geometry(xyz, src, poses),
            )

    @property
    def n_points(self) -> int:
        with self.lock:
            return int(self.points.alive.sum())

    def snapshot(self) -> MapSnapshot:
        with self.lock:
            p = self.points
            ids = np.flatnonzero(p.alive)
            index = np.full(p.n, -1, np.int64)
            index[ids] = np.arange(len(ids))
            kfs = list(self.keyframes.values())
            obs_p = [index[kf.obs_pid] for kf in kfs]
            obs_k = [np.full(len(kf.obs_pid), kf.id) for kf in kfs]
            obs_p_all = np.concatenate(obs_p) if kfs else np.zeros(0, np.int64)
            obs_k_all = np.concatenate(obs_k) if kfs else np.zeros(0, np.int64)
            ok = obs_p_all >= 0
            return MapSnapshot(
                version=self.version,
                point_ids=ids,
                points=p.xyz[ids].copy(),
                n_obs=p.n_obs[ids].copy(),
                source_keyframe=p.source_kf[ids].copy(),
                keyframe_ids=np.array([kf.id for kf in kfs], np.int64),
                keyframe_stamps_ns=np.array([kf.stamp_ns for kf in kfs], np.int64),
                keyframe_poses=np.array([invert(kf.T_cw) for kf in kfs]).reshape(-1, 4, 4),
                obs_point_index=obs_p_all[ok],
                obs_keyframe_id=obs_k_all[ok],
            )
