"""The mapping side of PTAM (thesis §3.1.1, Fig. 3.5).

:class:`MappingCore` is the algorithm (plain object, deterministic): insert a keyframe, find
more of the map in it, triangulate new points against the nearest keyframe by epipolar search,
cull bad points, adjust the newest keyframes locally; and a global adjustment when idle.
:class:`~monoexplore.slam.mapping_thread.MappingThread` wraps it in a thread.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from monoexplore.slam.bundle_adjust import BAResult, bundle_adjust
from monoexplore.slam.config import SlamConfig
from monoexplore.slam.features import detect_corners, patch_descriptors
from monoexplore.slam.initializer import InitialMap
from monoexplore.slam.keyframe_policy import centre_distances, nearest_keyframes
from monoexplore.slam.map import KeyFrame, SlamMap
from monoexplore.slam.map_optimiser import GlobalAdjustmentPolicy, adjust
from monoexplore.slam.pyramid import Frame, PinholeCamera, build_mosaic, small_blurry_image
from monoexplore.slam.tracker import Tracker
from monoexplore.slam.triangulation import (
    checked_triangulation,
    match_along_epipolar,
    refine_subpixel,
)


def keyframe_from_frame(kf_id: int, frame: Frame, T_cw: np.ndarray, cfg: SlamConfig) -> KeyFrame:
    sbi = small_blurry_image(frame.grey, cfg.sbi_size_px, cfg.sbi_blur_sigma_px)
    mosaic = build_mosaic(frame.levels, np.uint8)
    return KeyFrame(kf_id, frame.stamp_ns, T_cw.copy(), frame.levels, mosaic, sbi)


def as_frame(kf: KeyFrame) -> Frame:
    return Frame(kf.stamp_ns, kf.levels, build_mosaic(kf.levels))


class MappingCore:
    def __init__(self, smap: SlamMap, camera: PinholeCamera, config: SlamConfig,
                 global_policy: GlobalAdjustmentPolicy | None = None) -> None:
        self.map = smap
        self.cam = camera
        self.cfg = config
        self.global_policy = global_policy or GlobalAdjustmentPolicy()
        self.tracker = Tracker(camera, config)
        self.anchor_id: int | None = None
        self.global_ba_pending = False  # the thread runs a global adjustment when idle
        self.global_converged = False  # the last full global adjustment changed ~nothing
        self.kf_since_global = 0  # keyframes since the last full global adjustment
        self.global_stats: deque[dict[str, float]] = deque(maxlen=64)  # recent global runs
        self.pause: Callable[[], None] = lambda: None  # the thread wrapper gives way here
        self.ba_runner: Callable[..., BAResult] = bundle_adjust  # or a worker process

    # --- keyframe preparation ---
    def prepare(self, kf: KeyFrame) -> None:
        c = self.cfg
        if kf.corners is None:
            kf.corners = detect_corners(kf.levels, c.fast_threshold, c.shi_tomasi_min_score,
                                        c.feature_cell_px, c.max_corners_per_level,
                                        c.patch_size_px)
            kf.descriptors = patch_descriptors(kf.levels, kf.corners, c.patch_size_px)
            kf.targets = detect_corners(kf.levels, c.fast_threshold, 0.0, None, 4000,
                                        c.patch_size_px)
            kf.target_descriptors = patch_descriptors(kf.levels, kf.targets, c.patch_size_px)
        with self.map.lock:
            xyz = self.map.points.xyz[kf.obs_pid]
        if len(xyz):
            z = xyz @ kf.T_cw[2, :3] + kf.T_cw[2, 3]
            z = z[z > 0]
            if len(z):
                kf.mean_depth = float(np.median(z))

    # --- the first map ---
    def create_initial_map(self, init: InitialMap) -> tuple[KeyFrame, KeyFrame]:
        m, c = self.map, self.cfg
        kf0 = keyframe_from_frame(m.new_keyframe_id(), init.frame0, np.eye(4), c)
        kf1 = keyframe_from_frame(m.new_keyframe_id(), init.frame1, init.T1_cw, c)
        pid = m.add_points(init.points, kf0.id, init.px0, init.level0)
        kf0.add_observations(pid, init.px0, init.level0)
        kf1.add_observations(pid, init.px1, np.zeros(len(pid), np.int64))
        m.add_keyframe(kf0)
        m.add_keyframe(kf1)
        self.anchor_id = kf0.id
        adjust(m, [kf1.id], self.cam.K, kf0.id, c.ba_robust_c, c.ba_max_nfev)
        self._fix_baseline(kf1, float(np.linalg.norm(init.T1_cw[:3, 3])))
        for kf, other in ((kf0, kf1), (kf1, kf0)):
            self.prepare(kf)
            self.make_new_points(kf, other)
        adjust(m, [kf1.id], self.cam.K, kf0.id, c.ba_robust_c, c.ba_max_nfev)
        self._fix_baseline(kf1, float(np.linalg.norm(init.T1_cw[:3, 3])))
        for kf in (kf0, kf1):
            self.prepare(kf)
        return kf0, kf1

    def _fix_baseline(self, kf1: KeyFrame, baseline: float) -> None:
        """Scale the two-view map so the baseline keeps its chosen length (the gauge the
        two-keyframe adjustment leaves free)."""
        with self.map.lock:
            s = baseline / max(float(np.linalg.norm(kf1.T_cw[:3, 3])), 1e-12)
            T = kf1.T_cw.copy()
            T[:3, 3] *= s
            pid = np.flatnonzero(self.map.points.alive)
            self.map.update_geometry({kf1.id: T}, pid, self.map.points.xyz[pid] * s)

    # --- per keyframe ---
    def add_keyframe(self, kf: KeyFrame, should_abort: Callable[[], bool] | None = None) -> None:
        """Insert ``kf`` (carrying the tracker's measurements) and grow the map around it."""
        self.map.add_keyframe(kf)
        self.pause()
        self.prepare(kf)
        self.pause()
        self.refind(kf, None)
        neighbour = self.triangulation_partner(kf)
        if neighbour is not None:
            self.pause()
            new = self.make_new_points(kf, neighbour)
            for other in self.neighbours(kf, 4):
                if other.id != neighbour.id and len(new):
                    self.pause()
                    self.refind(other, new)
        self.cull()
        # the local adjustment runs to the end (bounded by ba_max_nfev): aborting it whenever
        # the next keyframe waits would, on a busy machine, leave the newest keyframes never
        # adjusted. Only the global adjustment gives way to new keyframes.
        self.local_ba(kf, None)
        self.prepare(kf)
        self.kf_since_global += 1
        self.global_ba_pending = self.global_policy.due(self.global_converged,
                                                        self.kf_since_global)

    def neighbours(self, kf: KeyFrame, k: int) -> list[KeyFrame]:
        with self.map.lock:
            others = [o for o in self.map.keyframes.values() if o.id != kf.id]
        if not others:
            return []
        poses = np.array([o.T_cw for o in others])
        return [others[i] for i in nearest_keyframes(kf.T_cw, poses, kf.mean_depth, k)]

    def triangulation_partner(self, kf: KeyFrame) -> KeyFrame | None:
        """The nearest keyframe with enough baseline for triangulation."""
        cands = self.neighbours(kf, 6)
        if not cands:
            return None
        d = centre_distances(kf.T_cw, np.array([o.T_cw for o in cands]))
        min_base = np.tan(np.deg2rad(self.cfg.min_triangulation_angle_deg)) * kf.mean_depth
        for o, dist in zip(cands, d, strict=True):
            if dist >= min_base:
                return o
        return None

    def make_new_points(self, kf: KeyFrame, other: KeyFrame) -> np.ndarray:
        """Epipolar search of ``kf``'s unused corners in ``other``, triangulate, add."""
        c = self.cfg
        assert kf.corners is not None and kf.descriptors is not None
        if other.targets is None:
            self.prepare(other)
        assert other.targets is not None and other.target_descriptors is not None
        corners, desc = kf.corners, kf.descriptors
        if len(kf.obs_px) and len(corners):
            d = cKDTree(kf.obs_px).query(corners.px, k=1)[0]  # nearest observation
            free = d > c.feature_cell_px / 2
        else:
            free = np.ones(len(corners), bool)
        idx = np.flatnonzero(free)
        sub = type(corners)(corners.px[idx], corners.level[idx], corners.score[idx])
        rng = (c.epipolar_depth_range[0] * kf.mean_depth, c.epipolar_depth_range[1] * kf.mean_depth)
        ia, ib = match_along_epipolar(kf.T_cw, other.T_cw, sub, desc[idx], other.targets,
                                      other.target_descriptors, rng, self.cam,
                                      c.epipolar_max_dist_px, c.epipolar_min_ncc, self.pause)
        if len(ia) == 0:
            return np.zeros(0, np.int64)
        level = sub.level[ia]
        self.pause()
        px_b, ok = refine_subpixel(kf.mosaic, as_frame(other).mosaic, sub.px[ia],
                                   other.targets.px[ib], level, c.patch_size_px)
        X, good = checked_triangulation(kf.T_cw, other.T_cw, sub.px[ia], px_b, level, self.cam,
                                        np.deg2rad(c.min_triangulation_angle_deg))
        keep = np.flatnonzero(ok & good)
        keep = keep[np.argsort(-sub.score[ia][keep])][: c.max_new_points_per_kf]
        if len(keep) == 0:
            return np.zeros(0, np.int64)
        pid = self.map.add_points(X[keep], kf.id, sub.px[ia][keep], level[keep])
        self.map.add_observations(kf.id, pid, sub.px[ia][keep], level[keep])
        self.map.add_observations(other.id, pid, px_b[keep], level[keep])
        return pid

    def refind(self, kf: KeyFrame, pid: np.ndarray | None) -> int:
        """Measure map points (``pid`` or all) in keyframe ``kf`` where it does not see them
        yet: PTAM's re-finding, which ties new keyframes to old parts of the map."""
        view = self.map.tracking_view(pid)
        mask = ~np.isin(view.ids, kf.obs_pid) & (view.source_kf != kf.id)
        if not mask.any():
            return 0
        view = view.subset(mask)
        frame = as_frame(kf)
        t = self.tracker
        vis = t.visible(view, kf.T_cw, len(kf.levels))
        if len(vis.idx) == 0:
            return 0
        self.pause()
        sel = np.arange(len(vis.idx))
        level = vis.natural_level
        tpl = t.templates(view, vis, sel, level, len(kf.levels))
        px, found = t._measure(frame, tpl, vis.px, level, 0, 3.0)
        err = np.linalg.norm(px - vis.px, axis=1)
        found &= err < 2.0 * 2.0**level
        f = np.flatnonzero(found)
        return self.map.add_observations(kf.id, view.ids[vis.idx[f]], px[f], level[f])

    def cull(self) -> None:
        """Remove points the tracker keeps failing to find, and points seen only once."""
        c = self.cfg
        with self.map.lock:
            p = self.map.points
            bad = p.alive & (p.n_attempted >= c.cull_min_attempts) & (
                p.n_found < c.cull_min_found_ratio * p.n_attempted)
            bad |= p.alive & (p.n_obs < 2)
            self.map.remove_points(np.flatnonzero(bad))

    # --- bundle adjustment ---
    def local_ba(self, kf: KeyFrame, should_abort=None) -> None:
        window = [kf.id] + [o.id for o in self.neighbours(kf, self.cfg.local_ba_keyframes - 1)]
        adjust(self.map, window, self.cam.K, self.anchor_id, self.cfg.ba_robust_c,
               self.cfg.ba_max_nfev, should_abort, self.pause, self.ba_runner)

    def global_ba(self, should_abort=None) -> bool:
        """Adjust every keyframe but the first; True if it ran to the end. After a run that
        found the map converged (:class:`GlobalAdjustmentPolicy`), the next one waits for
        ``rerun_after_kf`` new keyframes; an aborted run stays pending."""
        with self.map.lock:
            ids = list(self.map.keyframes)
        pol = self.global_policy
        stats = adjust(self.map, ids, self.cam.K, self.anchor_id, self.cfg.ba_robust_c,
                       min(self.cfg.ba_max_nfev, pol.max_nfev_per_round), should_abort,
                       self.pause, self.ba_runner)
        if stats is not None:
            self.global_stats.append(stats)
        done = stats is None or not stats["aborted"]
        if done:
            self.global_ba_pending = False
            self.global_converged = pol.converged(stats)
            self.kf_since_global = 0
        return done
