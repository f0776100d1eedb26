"""Relocalisation after tracking is lost (thesis §3.1.1, last paragraph; PTAM).

The frame's small blurred image is compared with every keyframe's (one matrix product of
zero-mean, unit-norm vectors: the ZNCC); the best keyframes are candidates. For each, the image
shift between the two small images (phase correlation: PTAM aligns them by ESM to guess the
rotation) seeds pyramidal Lucas-Kanade, which follows the keyframe's observed points into the
frame, and the pose is solved by PnP inside RANSAC; without enough inliers the keyframe's own
pose is the guess. The caller re-tracks from the guess and accepts it only if tracking is good.
"""

from __future__ import annotations

import cv2
import numpy as np

from monoexplore.slam.config import SlamConfig
from monoexplore.slam.initializer import track_lk
from monoexplore.slam.map import KeyFrame, TrackingView
from monoexplore.slam.motion import image_shift
from monoexplore.slam.pyramid import Frame, PinholeCamera


def rank_keyframes(sbi: np.ndarray, keyframes: list[KeyFrame]) -> np.ndarray:
    """Keyframe indices, best first, by ZNCC of the small blurry images."""
    if not keyframes:
        return np.zeros(0, int)
    S = np.stack([kf.sbi for kf in keyframes])
    return np.argsort(-(S @ sbi))


def pnp_pose(xyz: np.ndarray, px: np.ndarray, K: np.ndarray, threshold_px: float,
             min_inliers: int) -> np.ndarray | None:
    """T_cw from 2-D/3-D correspondences by RANSAC PnP (OpenCV), or None."""
    if len(xyz) < max(min_inliers, 6):
        return None
    cv2.setRNGSeed(0)
    ok, rvec, tvec, inl = cv2.solvePnPRansac(
        xyz.astype(np.float64), px.astype(np.float64), K, None, iterationsCount=200,
        reprojectionError=threshold_px, confidence=0.999, flags=cv2.SOLVEPNP_SQPNP,
    )
    if not ok or inl is None or len(inl) < min_inliers:
        return None
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


class Relocaliser:
    def __init__(self, camera: PinholeCamera, config: SlamConfig) -> None:
        self.cam = camera
        self.cfg = config

    def guesses(self, frame: Frame, sbi: np.ndarray,
                views: list[TrackingView]) -> list[tuple[int, np.ndarray]]:
        """Candidate poses ``(view index, T_cw)``, most promising first, over the keyframes
        of every map in ``views`` (the active map and the ones kept from before)."""
        kfs = [(v, kf) for v, view in enumerate(views) for kf in view.keyframes.values()]
        out: list[tuple[int, np.ndarray]] = []
        for i in rank_keyframes(sbi, [kf for _, kf in kfs])[: self.cfg.reloc_candidates]:
            v, kf = kfs[int(i)]
            T = self._pnp_from_keyframe(frame, sbi, kf, views[v])
            out.append((v, T if T is not None else views[v].kf_poses[kf.id]))
        return out

    def _pnp_from_keyframe(self, frame: Frame, sbi: np.ndarray, kf: KeyFrame,
                           view: TrackingView) -> np.ndarray | None:
        if len(view.ids) == 0 or len(kf.obs_pid) == 0:
            return None
        pos = np.clip(np.searchsorted(view.ids, kf.obs_pid), 0, len(view.ids) - 1)
        known = np.flatnonzero(view.ids[pos] == kf.obs_pid)  # points still in the map
        step = max(1, len(known) // self.cfg.reloc_max_points)
        known = known[::step]  # a spread subset keeps the cost per frame low
        shift, _ = image_shift(kf.sbi, sbi, self.cfg.sbi_size_px,
                                  (self.cam.width, self.cam.height))
        px, ok = track_lk(kf.levels[0], frame.grey, kf.obs_px[known], 1.5, shift)
        if ok.sum() < self.cfg.reloc_min_inliers:
            return None
        xyz = view.xyz[pos[known]][ok]
        return pnp_pose(xyz, px[ok], self.cam.K, 3.0, self.cfg.reloc_min_inliers)
