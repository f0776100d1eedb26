"""Stereo initialisation (thesis §3.1.1, Fig. 3.4): FAST corners of a first keyframe tracked
with pyramidal Lucas-Kanade while the camera translates, then the essential matrix, its
physical decomposition and triangulation give the first map.

The map's scale is arbitrary: the baseline between the two views is set to
``init_baseline_units`` unless a known metric baseline (e.g. from the altimeter) is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.slam.config import SlamConfig
from monoexplore.slam.features import detect_corners
from monoexplore.slam.pyramid import Frame, PinholeCamera
from monoexplore.slam.two_view import parallax_angles, relative_pose

_LK = {
    "winSize": (21, 21),
    "maxLevel": 3,
    "criteria": (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
}


@dataclass(frozen=True)
class InitialMap:
    frame0: Frame
    frame1: Frame
    T1_cw: np.ndarray  # second view; the first is the identity
    points: np.ndarray  # (N, 3) world = first camera frame
    px0: np.ndarray  # (N, 2) corners in the first view
    px1: np.ndarray  # (N, 2) tracked positions in the second view
    level0: np.ndarray  # (N,) detection level of each corner


def track_lk(img0: np.ndarray, img1: np.ndarray, pts: np.ndarray, max_fb_px: float = 1.0,
             shift: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pyramidal LK with a forward-backward check, optionally starting from ``pts + shift``;
    (new positions, ok mask)."""
    if len(pts) == 0:
        return pts, np.zeros(0, bool)
    p0 = pts.astype(np.float32).reshape(-1, 1, 2)
    if shift is None:
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, None, **_LK)
    else:
        guess = (p0 + np.asarray(shift, np.float32).reshape(1, 1, 2)).astype(np.float32)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, guess,
                                              flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **_LK)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(img1, img0, p1, None, **_LK)
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < max_fb_px)
    return p1.reshape(-1, 2).astype(np.float64), ok


class TwoViewInitialiser:
    """Plain object: ``step(frame)`` until it returns an :class:`InitialMap`."""

    def __init__(self, camera: PinholeCamera, config: SlamConfig) -> None:
        self.camera = camera
        self.cfg = config
        self.known_baseline: float | None = None
        self.reset()

    def reset(self) -> None:
        self._ref: Frame | None = None
        self._prev: Frame | None = None
        self._px0 = np.zeros((0, 2))
        self._lv0 = np.zeros(0, int)
        self._cur = np.zeros((0, 2))
        self._frames = 0

    @property
    def n_tracks(self) -> int:
        return len(self._cur)

    def _start(self, frame: Frame) -> None:
        c = self.cfg
        corners = detect_corners(frame.levels, c.fast_threshold, c.shi_tomasi_min_score,
                                 c.feature_cell_px, c.max_corners_per_level, c.patch_size_px)
        self.reset()
        if len(corners) >= c.init_min_tracks:
            self._ref = self._prev = frame
            self._px0, self._lv0, self._cur = corners.px, corners.level, corners.px.copy()

    def step(self, frame: Frame) -> InitialMap | None:
        if self._ref is None or self._prev is None:
            self._start(frame)
            return None
        cur, ok = track_lk(self._prev.grey, frame.grey, self._cur)
        ok &= self.camera.in_image(cur, self.cfg.patch_size_px)
        self._px0, self._lv0, self._cur = self._px0[ok], self._lv0[ok], cur[ok]
        self._prev = frame
        self._frames += 1
        if len(self._cur) < self.cfg.init_min_tracks or self._frames > self.cfg.init_max_frames:
            self._start(frame)
            return None
        return self._try_two_view(frame)

    def _try_two_view(self, frame: Frame) -> InitialMap | None:
        c = self.cfg
        if np.median(np.linalg.norm(self._cur - self._px0, axis=1)) < 8.0:
            return None  # too little motion to bother
        x0, x1 = self.camera.normalise(self._px0), self.camera.normalise(self._cur)
        rel = relative_pose(x0, x1, c.init_ransac_threshold_px / self.camera.fx,
                            np.deg2rad(c.min_triangulation_angle_deg))
        if rel is None or rel.inliers.mean() < c.init_min_inlier_ratio:
            return None
        par = np.rad2deg(np.median(parallax_angles(rel.R, x0[rel.inliers], x1[rel.inliers])))
        if par < c.init_min_parallax_deg or rel.inliers.sum() < c.init_min_points:
            return None
        b = self.known_baseline if self.known_baseline else c.init_baseline_units
        T1 = np.eye(4)
        T1[:3, :3], T1[:3, 3] = rel.R, rel.t * b
        inl = rel.inliers
        assert self._ref is not None
        return InitialMap(self._ref, frame, T1, rel.points[inl] * b, self._px0[inl],
                          self._cur[inl], self._lv0[inl])
