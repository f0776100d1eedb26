"""Pinhole camera with radial-tangential (plumb-bob) distortion, thesis eqs. 3.1-3.3.

Stored and exchanged as ROS ``camera_info`` YAML (the format of ``camera_calibration``):
``image_width``, ``image_height``, ``camera_name``, ``camera_matrix``, ``distortion_model``
(``plumb_bob``), ``distortion_coefficients`` (k1 k2 p1 p2 k3), ``rectification_matrix``,
``projection_matrix``. OpenCV does the (un)distortion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from monoexplore.errors import CalibrationError


@dataclass(frozen=True)
class CameraModel:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    name: str = "front"

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.p1, self.p2, self.k3)
        if not all(math.isfinite(v) for v in vals):
            raise CalibrationError("calibration has a non-finite value")
        if self.width <= 0 or self.height <= 0:
            raise CalibrationError(f"image size must be positive, got {self.width}x{self.height}")
        if self.fx <= 0 or self.fy <= 0:
            raise CalibrationError(f"focal lengths must be positive, got fx={self.fx} fy={self.fy}")
        if not (0 <= self.cx <= self.width and 0 <= self.cy <= self.height):
            raise CalibrationError(
                f"principal point ({self.cx}, {self.cy}) lies outside the "
                f"{self.width}x{self.height} image"
            )

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """OpenCV order: k1, k2, p1, p2, k3."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def is_distorted(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Eqs. 3.1-3.2 applied to undistorted normalised coordinates (N, 2)."""
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1 + self.k1 * r2 + self.k2 * r2 * r2 + self.k3 * r2 * r2 * r2
        xd = x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
        yd = y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
        return np.stack([xd, yd], axis=1)

    def project(self, pts_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3), z forward, to distorted pixels (N, 2) (eq. 3.21 CamProj)."""
        pts = np.asarray(pts_cam, dtype=float).reshape(-1, 3)
        xy = pts[:, :2] / pts[:, 2:3]
        d = self.distort_normalized(xy)
        return np.stack([self.fx * d[:, 0] + self.cx, self.fy * d[:, 1] + self.cy], axis=1)

    def undistort_points(self, px: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) to undistorted normalised coordinates (N, 2)."""
        px = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
        if len(px) == 0:
            return np.zeros((0, 2))
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9)
        out = cv2.undistortPoints(px, self.K, self.dist, None, None, None, crit)
        return out.reshape(-1, 2)

    def horizontal_fov_rad(self) -> float:
        """Full horizontal field of view of the distorted image along the principal row."""
        edges = np.array([[0.0, self.cy], [float(self.width), self.cy]])
        xy = self.undistort_points(edges)
        return float(math.atan(-xy[0, 0]) + math.atan(xy[1, 0]))

    # --- ROS camera_info YAML ----------------------------------------------------------------

    def to_camera_info(self) -> dict:
        K = self.K
        P = np.hstack([K, np.zeros((3, 1))])
        return {
            "image_width": int(self.width),
            "image_height": int(self.height),
            "camera_name": self.name,
            "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in K.ravel()]},
            "distortion_model": "plumb_bob",
            "distortion_coefficients": {
                "rows": 1,
                "cols": 5,
                "data": [float(v) for v in self.dist],
            },
            "rectification_matrix": {
                "rows": 3,
                "cols": 3,
                "data": [float(v) for v in np.eye(3).ravel()],
            },
            "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P.ravel()]},
        }

    def save_yaml(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_camera_info(), sort_keys=False))

    @classmethod
    def from_camera_info(cls, info: dict, source: str = "camera_info") -> CameraModel:
        def need(key: str) -> object:
            if not isinstance(info, dict) or key not in info:
                raise CalibrationError(f"{source}: missing '{key}'")
            return info[key]

        def matrix(key: str, n: int) -> list[float]:
            m = need(key)
            data = m.get("data") if isinstance(m, dict) else None
            if not isinstance(data, list) or len(data) != n:
                raise CalibrationError(f"{source}: '{key}.data' must hold {n} numbers")
            try:
                vals = [float(v) for v in data]
            except (TypeError, ValueError) as exc:
                raise CalibrationError(f"{source}: '{key}.data' must hold numbers") from exc
            if not all(math.isfinite(v) for v in vals):
                raise CalibrationError(f"{source}: '{key}.data' has a non-finite value")
            return vals

        width, height = need("image_width"), need("image_height")
        if not isinstance(width, int) or not isinstance(height, int):
            raise CalibrationError(f"{source}: image_width/image_height must be integers")
        model = need("distortion_model")
        if model not in ("plumb_bob", "rational_polynomial"):
            raise CalibrationError(
                f"{source}: distortion_model '{model}' not supported (use plumb_bob)"
            )
        K = matrix("camera_matrix", 9)
        if K[1] != 0.0 or K[3] != 0.0 or K[6:] != [0.0, 0.0, 1.0]:
            raise CalibrationError(f"{source}: camera_matrix is not an upper-triangular K")
        dist_m = need("distortion_coefficients")
        d = dist_m.get("data") if isinstance(dist_m, dict) else None
        if not isinstance(d, list) or len(d) < 4:
            raise CalibrationError(f"{source}: 'distortion_coefficients.data' needs >= 4 numbers")
        d = [float(v) for v in d] + [0.0] * (5 - len(d))
        name = info.get("camera_name", "front")
        return cls(
            width=width,
            height=height,
            fx=K[0],
            fy=K[4],
            cx=K[2],
            cy=K[5],
            k1=d[0],
            k2=d[1],
            p1=d[2],
            p2=d[3],
            k3=d[4],
            name=str(name),
        )

    @classmethod
    def load_yaml(cls, path: str | Path) -> CameraModel:
        p = Path(path)
        try:
            info = yaml.safe_load(p.read_text())
        except FileNotFoundError as exc:
            raise CalibrationError(f"{p}: calibration file not found") from exc
        except yaml.YAMLError as exc:
            raise CalibrationError(f"{p}: not valid YAML ({exc})") from exc
        return cls.from_camera_info(info, source=str(p))


def ardrone_front_camera() -> CameraModel:
    """The simulated AR.Drone 2.0 front camera: 640x360, 81 deg horizontal FOV (thesis §4.1.1).

    Moderate barrel distortion; ``fx`` is chosen so that the *distorted* image spans 81 deg.
    """
    k1, k2, p1, p2 = -0.12, 0.03, 0.0008, -0.0005
    half = math.tan(math.radians(40.5))
    r2 = half * half
    xd = half * (1 + k1 * r2 + k2 * r2 * r2) + p2 * (r2 + 2 * half * half)
    fx = 320.0 / xd
    return CameraModel(640, 360, fx, fx, 320.0, 180.0, k1, k2, p1, p2, 0.0, "ardrone_front")


def tello_camera() -> CameraModel:
    """A DJI/Ryze Tello's front camera as it streams (960x720, plumb-bob): tello_ros's
    ``camera_info.yaml`` (other units within ~0.5 % in f, +-30 px in c; ~55 deg horizontal
    field of view; ../shared/HARDWARE.md). Calibrate your own with ``monoexplore calibrate``."""
    return CameraModel(960, 720, 921.2, 919.0, 459.9, 351.2, -0.0335, 0.1052, 0.0013, -0.0066,
                       0.0, "tello_front")
