"""Frame preparation: validate, grey, undistort (thesis eqs. 3.1-3.3 via OpenCV), pyramid.

The SLAM works on *undistorted* images with the pinhole matrix ``K`` of the calibration (the
distorted rim that falls outside is dropped), so projection is the plain eq. 3.3 and patch
search, epipolar lines and triangulation need no distortion model. Pyramid level ``L`` pixel
``x_L`` is level-0 pixel ``x_L * 2**L`` (``cv2.pyrDown`` keeps even samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.errors import SensorError
from monoexplore.geometry.camera import CameraModel


@dataclass(frozen=True)
class PinholeCamera:
    """The undistorted camera the SLAM works in (eq. 3.3, no distortion)."""

    width: int
    height: int
    K: np.ndarray

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def K_inv(self) -> np.ndarray:
        return np.linalg.inv(self.K)

    def project(self, pts_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) -> pixels (N, 2)."""
        z = pts_cam[:, 2:3]
        return (pts_cam[:, :2] / z) * np.diag(self.K)[:2] + self.K[:2, 2]

    def normalise(self, px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> normalised image coordinates (N, 2)."""
        return (px - self.K[:2, 2]) / np.diag(self.K)[:2]

    def in_image(self, px: np.ndarray, margin: float) -> np.ndarray:
        return (
            (px[:, 0] >= margin)
            & (px[:, 1] >= margin)
            & (px[:, 0] <= self.width - 1 - margin)
            & (px[:, 1] <= self.height - 1 - margin)
        )


class Undistorter:
    """Precomputed remap tables from the distorted camera to :class:`PinholeCamera`."""

    def __init__(self, camera: CameraModel) -> None:
        self.source = camera
        self.pinhole = PinholeCamera(camera.width, camera.height, camera.K.copy())
        size = (camera.width, camera.height)
        self._map1, self._map2 = cv2.initUndistortRectifyMap(
            camera.K, camera.dist, None, camera.K, size, cv2.CV_16SC2
        )
        self._identity = not camera.is_distorted

    def __call__(self, grey: np.ndarray) -> np.ndarray:
        if self._identity:
            return grey
        return cv2.remap(grey, self._map1, self._map2, cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)


@dataclass(frozen=True)
class Mosaic:
    """All pyramid levels side by side in one image, so a single ``cv2.remap`` samples patches
    at any level: level ``L`` pixel ``x`` is mosaic pixel ``x + offsets[L]``."""

    image: np.ndarray
    offsets: np.ndarray  # (L, 2) x, y
    sizes: np.ndarray  # (L, 2) w, h

    def to_mosaic(self, px0: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Level-0 pixels (N, 2) measured at ``level`` (N,) -> mosaic coordinates."""
        return px0 / (2.0 ** level)[:, None] + self.offsets[level]

    def from_mosaic(self, m: np.ndarray, level: np.ndarray) -> np.ndarray:
        return (m - self.offsets[level]) * (2.0 ** level)[:, None]

    def bounds(self, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = self.offsets[level]
        return lo, lo + self.sizes[level] - 1.0


def build_mosaic(levels: tuple[np.ndarray, ...], dtype: type = np.float32) -> Mosaic:
    """Level 0 on the left; level 1 top right; deeper levels in a row below level 1."""
    h0, w0 = levels[0].shape
    offsets = [(0, 0)]
    if len(levels) > 1:
        offsets.append((w0, 0))
        x = w0
        for lv in levels[2:]:
            offsets.append((x, levels[1].shape[0]))
            x += lv.shape[1]
    width = max([w0] + [o[0] + lv.shape[1] for o, lv in zip(offsets, levels, strict=True)])
    img = np.zeros((h0, width), dtype)
    for (x, y), lv in zip(offsets, levels, strict=True):
        img[y:y + lv.shape[0], x:x + lv.shape[1]] = lv
    sizes = np.array([(lv.shape[1], lv.shape[0]) for lv in levels], float)
    return Mosaic(img, np.array(offsets, float), sizes)


@dataclass(frozen=True)
class Frame:
    """One undistorted frame: uint8 pyramid and a float32 mosaic for sub-pixel patch search."""

    stamp_ns: int
    levels: tuple[np.ndarray, ...]
    mosaic: Mosaic

    @property
    def grey(self) -> np.ndarray:
        return self.levels[0]


def to_grey(data: np.ndarray, width: int, height: int) -> np.ndarray:
    """Validate an image array and convert it to grey uint8; :class:`SensorError` if wrong."""
    if not isinstance(data, np.ndarray):
        raise SensorError(f"image data must be a NumPy array, got {type(data).__name__}")
    if data.dtype != np.uint8:
        raise SensorError(f"image must be uint8, got {data.dtype}")
    if data.ndim not in (2, 3) or (data.ndim == 3 and data.shape[2] not in (1, 3)):
        raise SensorError(f"image must be (h, w) or (h, w, 3), got shape {data.shape}")
    if data.shape[:2] != (height, width):
        raise SensorError(
            f"image is {data.shape[1]}x{data.shape[0]}, the calibration is {width}x{height}"
        )
    if data.ndim == 2:
        return data
    if data.shape[2] == 1:
        return data[:, :, 0]
    return cv2.cvtColor(data, cv2.COLOR_RGB2GRAY)


def brighten(grey: np.ndarray, target_mean: float, max_gain: float) -> np.ndarray:
    """(ours) A dark frame times one gain, ``min(max_gain, target_mean / mean)`` (saturating);
    a frame whose mean is at least ``target_mean`` is returned unchanged. Sub-sampled mean."""
    mean = float(grey[::4, ::4].mean())
    if mean >= target_mean or max_gain <= 1.0:
        return grey
    gain = max_gain if mean <= 0.0 else min(max_gain, target_mean / mean)
    return cv2.convertScaleAbs(grey, alpha=gain)


def build_pyramid(grey: np.ndarray, n_levels: int) -> tuple[np.ndarray, ...]:
    """Four-level image pyramid by repeated smoothing and subsampling (§3.1.1)."""
    levels = [grey]
    for _ in range(n_levels - 1):
        levels.append(cv2.pyrDown(levels[-1]))
    return tuple(levels)


def make_frame(grey_undistorted: np.ndarray, stamp_ns: int, n_levels: int) -> Frame:
    levels = build_pyramid(np.ascontiguousarray(grey_undistorted), n_levels)
    return Frame(stamp_ns, levels, build_mosaic(levels))


def small_blurry_image(grey: np.ndarray, size: tuple[int, int], sigma: float) -> np.ndarray:
    """PTAM's relocalisation descriptor: a small, blurred, zero-mean, unit-norm image (flat)."""
    small = cv2.resize(grey, size, interpolation=cv2.INTER_AREA).astype(np.float32)
    small = cv2.GaussianBlur(small, (0, 0), sigma)
    v = small.ravel() - small.mean()
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-6 else v
