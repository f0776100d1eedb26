"""Floor view: dense proof of visible floor from two frames and the floor-plane homography
(issue 11; ours).

A keyframe SLAM measures a few hundred corners per frame, most of them on textured walls, so
free space proven only by rays to those points stays sparse. The floor, though, is textured
in every room and the camera sees it from ~2.3 m to several metres ahead. Two frames whose
camera poses are known (the fused pose: metric, with the altimeter's height over the floor)
relate every floor pixel by the plane-induced homography of the floor (Hartley & Zisserman
§13.1). Each pixel of the newer frame is back-projected onto the floor plane, projected into
the older frame, and the two images compared there by normalised cross-correlation over a
small window. A pixel is *floor* when

- its window is textured (a plain surface matches any hypothesis and proves nothing),
- the floor hypothesis matches (NCC >= ``min_ncc``), and
- the same test against a plane ``alt_height_m`` above the floor moves the predicted pixel by
  at least ``min_disparity_px`` and matches clearly worse (``min_ncc_margin``): the baseline
  separates "on the floor" from "a surface ``alt_height_m`` up". Pure rotation gives no
  separation and proves nothing.

A floor pixel's floor point is a line of sight from the camera down to the floor: the
exploration node integrates it like a measured map point (the cell under it is empty to the
floor, the ray's low part is navigable). Low plain furniture has no texture on top and is
never proven; a textured top sits above the floor plane and fails the second test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.errors import ConfigError
from monoexplore.geometry.camera import CameraModel


@dataclass(frozen=True, slots=True)
class FloorViewConfig:
    enabled: bool = True
    period_ms: int = 200  # one floor test per this much time (the newest frame)
    stride_px: int = 4  # test every stride-th pixel (full-resolution pixels)
    blur_sigma_px: float = 1.2  # Gaussian blur before sampling (JPEG, aliasing, pose error)
    window_px: int = 5  # NCC window (in tested pixels)
    min_std: float = 3.0  # grey-level std in the window below this: untextured
    min_ncc: float = 0.8
    min_ncc_margin: float = 0.25
    # the competing planes' heights above the floor: a floor pixel must match clearly better
    # than on any of them (one plane is not enough: wood grain along the baseline matches a
    # desk top at 0.75 m as well as the floor)
    alt_heights_m: tuple[float, ...] = (0.2, 0.4, 0.7, 1.0)
    # floor vs lowest-plane predictions at least this far apart: a wall pixel at height z
    # passes for floor when its displacement (~ z / alt * disparity) is within the NCC's
    # tolerance (~1.5 px), and lands D * h / (h - z) away instead of D
    min_disparity_px: float = 8.0
    min_camera_height_m: float = 0.6  # lower, the floor is seen too flat to tell
    # the NCC accepts a surface this far (pixels, in the older frame) from the floor
    # hypothesis: a pixel with disparity d may lie up to z = alt * tol / d above the floor,
    # so its point is pulled back along the ray to that height (the nearest place it can be)
    match_tolerance_px: float = 6.0  # measured: 6 px keeps a box face out (tests)
    min_baseline_m: float = 0.2  # a pair's camera centres at least this far apart ...
    max_baseline_m: float = 1.2
    max_pair_gap_s: float = 3.0  # ... and at most this far apart in time
    max_pair_rotation_deg: float = 35.0
    max_range_m: float = 5.0  # floor points at most this far (horizontally) from the camera
    history: int = 16  # frames kept for pairing

    def __post_init__(self) -> None:
        if self.stride_px < 1 or self.window_px < 3 or self.window_px % 2 == 0:
            raise ConfigError("floor_view: stride_px >= 1 and an odd window_px >= 3 required")
        if not 0.0 < self.min_ncc <= 1.0 or not 0.0 <= self.min_ncc_margin <= 2.0:
            raise ConfigError("floor_view: min_ncc in (0, 1], min_ncc_margin in [0, 2]")
        if not 0.0 < self.min_baseline_m < self.max_baseline_m:
            raise ConfigError("floor_view: need 0 < min_baseline_m < max_baseline_m")
        if not self.alt_heights_m or not all(
                math.isfinite(h) and h > 0 for h in self.alt_heights_m):
            raise ConfigError("floor_view.alt_heights_m: one or more heights > 0")
        for name in ("min_disparity_px", "match_tolerance_px", "max_pair_gap_s", "max_range_m",
                     "blur_sigma_px", "min_std", "max_pair_rotation_deg"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"floor_view.{name} must be positive, got {v}")
        if self.period_ms <= 0 or self.history < 2:
            raise ConfigError("floor_view: period_ms > 0 and history >= 2 required")


@dataclass(frozen=True, slots=True)
class FloorFrame:
    """A grey frame (blurred, float32) and its camera pose in the map frame."""

    stamp_ns: int
    grey: np.ndarray
    T_map_cam: np.ndarray


class FloorView:
    """The per-camera part: pixel grid, its undistorted rays, the frame history."""

    def __init__(self, camera: CameraModel, cfg: FloorViewConfig) -> None:
        self.camera, self.cfg = camera, cfg
        s = cfg.stride_px
        v, u = np.mgrid[s // 2:camera.height:s, s // 2:camera.width:s]
        self.shape = u.shape
        px = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
        xy = camera.undistort_points(px)  # normalised, undistorted (N, 2)
        self.rays = np.hstack([xy, np.ones((len(xy), 1))])
        self.frames: list[FloorFrame] = []

    def prepare(self, image: np.ndarray, stamp_ns: int, T_map_cam: np.ndarray) -> FloorFrame:
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        g = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), self.cfg.blur_sigma_px)
        return FloorFrame(stamp_ns, g, np.asarray(T_map_cam, dtype=float))

    def pick_partner(self, b: FloorFrame) -> FloorFrame | None:
        """The kept frame with the longest baseline to ``b`` within the limits (time,
        baseline, rotation): the longer the baseline, the sharper the floor test."""
        c = self.cfg
        best, best_base = None, 0.0
        for a in self.frames:
            gap = (b.stamp_ns - a.stamp_ns) * 1e-9
            if gap <= 0 or gap > c.max_pair_gap_s:
                continue
            base = float(np.linalg.norm(b.T_map_cam[:3, 3] - a.T_map_cam[:3, 3]))
            R = a.T_map_cam[:3, :3].T @ b.T_map_cam[:3, :3]
            rot = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))
            if (c.min_baseline_m <= base <= c.max_baseline_m and rot <= c.max_pair_rotation_deg
                    and base > best_base):
                best, best_base = a, base
        return best

    def add(self, frame: FloorFrame) -> np.ndarray:
        """Keep ``frame``; return the floor points (map frame, (N, 3), z >= floor) it proves
        against the best partner kept before it (none: an empty array)."""
        low = frame.T_map_cam[2, 3] < self.cfg.min_camera_height_m
        a = None if low else self.pick_partner(frame)
        self.frames.append(frame)
        del self.frames[:-self.cfg.history]
        if a is None:
            return np.zeros((0, 3))
        return floor_points(self.camera, self.rays, self.shape, a, frame, self.cfg)


def _plane_hits(rays_map: np.ndarray, centre: np.ndarray, z: float) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Where the rays from ``centre`` meet the horizontal plane at height ``z`` (and which
    rays go down to it)."""
    dz = rays_map[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (z - centre[2]) / dz
    ok = (dz < -1e-6) & (t > 0)
    return centre + t[:, None] * rays_map, ok


def _project(camera: CameraModel, T_map_cam: np.ndarray, X: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    R, c = T_map_cam[:3, :3], T_map_cam[:3, 3]
    Xc = (X - c) @ R  # R^T (X - c), row-wise
    ok = Xc[:, 2] > 0.1
    Xc = np.where(ok[:, None], Xc, np.array([0.0, 0.0, 1.0]))
    uv = camera.project(Xc)
    return uv, ok


def _ncc(a: np.ndarray, b: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Windowed NCC of two equal-shape float32 images and the window std of ``b``."""
    box = lambda x: cv2.boxFilter(x, -1, (k, k), normalize=True,  # noqa: E731
                                  borderType=cv2.BORDER_REFLECT)
    ma, mb = box(a), box(b)
    va = np.maximum(box(a * a) - ma * ma, 0.0)
    vb = np.maximum(box(b * b) - mb * mb, 0.0)
    cov = box(a * b) - ma * mb
    return cov / np.sqrt(va * vb + 1e-6), np.sqrt(vb)


def _warp(grey: np.ndarray, uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    maps = uv.astype(np.float32).reshape(*shape, 2)
    return cv2.remap(grey, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def floor_points(camera: CameraModel, rays_cam: np.ndarray, shape: tuple[int, int],
                 a: FloorFrame, b: FloorFrame, cfg: FloorViewConfig) -> np.ndarray:
    """Points (map frame) of ``b``'s tested pixels proven floor against ``a``: each where its
    ray is at the highest height the test leaves possible (``match_tolerance_px``)."""
    Rb, cb = b.T_map_cam[:3, :3], b.T_map_cam[:3, 3]
    rays = rays_cam @ Rb.T
    X, ok = _plane_hits(rays, cb, 0.0)
    ok &= np.hypot(X[:, 0] - cb[0], X[:, 1] - cb[1]) <= cfg.max_range_m
    uv, in_a = _project(camera, a.T_map_cam, X)
    m = 2.0
    inside = ((uv[:, 0] >= m) & (uv[:, 0] < camera.width - 1 - m) & (uv[:, 1] >= m)
              & (uv[:, 1] < camera.height - 1 - m))
    ok &= in_a & inside
    # each competing plane's prediction in a, and whether b's ray reaches it (a plane above
    # the camera is not a candidate for b's pixels)
    alts = []
    for h in cfg.alt_heights_m:
        Y, down = _plane_hits(rays, cb, h)
        uv_h, in_h = _project(camera, a.T_map_cam, Y)
        alts.append((h, uv_h, down & in_h))
    # the lowest competing plane must be told apart by the baseline (the others lie further)
    _, uv_low, ok_low = min(alts, key=lambda t: t[0])
    disparity = np.hypot(*(uv - uv_low).T)
    ok &= ok_low & (disparity >= cfg.min_disparity_px)
    if not ok.any():
        return np.zeros((0, 3))
    s = cfg.stride_px
    grid_b = np.ascontiguousarray(b.grey[s // 2::s, s // 2::s])  # the tested pixels of b
    ncc, std = _ncc(_warp(a.grey, uv, shape), grid_b, cfg.window_px)
    ncc_alt = np.full(shape, -1.0, dtype=np.float32)
    for _, uv_h, ok_h in alts:
        c, _ = _ncc(_warp(a.grey, uv_h, shape), grid_b, cfg.window_px)
        ncc_alt = np.maximum(ncc_alt, np.where(ok_h.reshape(shape), c, -1.0))
    # every pixel of the window must be testable: erode the validity mask by the window
    valid = cv2.erode(ok.reshape(shape).astype(np.uint8),
                      np.ones((cfg.window_px, cfg.window_px), np.uint8)).astype(bool)
    floor = (valid & (std >= cfg.min_std) & (ncc >= cfg.min_ncc)
             & (ncc - ncc_alt >= cfg.min_ncc_margin))
    f = floor.ravel()
    z_max = min(cfg.alt_heights_m) * cfg.match_tolerance_px / disparity[f]
    pts = cb + ((z_max - cb[2]) / rays[f, 2])[:, None] * rays[f]  # on the ray at z_max
    # one point per 5 cm floor bin: neighbouring pixels prove the same cells
    _, first = np.unique(np.floor(pts[:, :2] / 0.05).astype(np.int64), axis=0,
                         return_index=True)
    return pts[np.sort(first)]
