"""The pose prediction of the tracker (thesis §3.1.1: "a decaying velocity model"), with
PTAM's rotation estimator: the image shift between the previous and the current small blurred
image gives the camera's rotation since the last frame, which replaces the rotation of the
velocity model (and its sideways translation, which a shift cannot tell from a rotation)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from monoexplore.geometry.transforms import rot_x, rot_y
from monoexplore.slam.se3 import scaled_motion


def image_shift(sbi_from: np.ndarray, sbi_to: np.ndarray, size: tuple[int, int],
                full_size: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Level-0 pixel shift (2,) moving the first small image onto the second, by phase
    correlation, and the correlation's response (0-1, how peaked it is). ``size`` and
    ``full_size`` are (width, height) of the small and the full image: each axis is scaled
    by its own ratio (the small image need not have the full image's aspect: 64 x 36 of a
    4:3 frame is squeezed vertically by a third)."""
    w, h = size
    fw, fh = full_size
    a = sbi_from.reshape(h, w).astype(np.float64)
    b = sbi_to.reshape(h, w).astype(np.float64)
    (dx, dy), response = cv2.phaseCorrelate(a, b, cv2.createHanningWindow((w, h), cv2.CV_64F))
    return np.array([dx * (fw / w), dy * (fh / h)]), float(response)


def rotation_from_shift(shift_px: np.ndarray, focal_px: float,
                        focal_y_px: float | None = None) -> np.ndarray:
    """Camera rotation R (new <- old camera) that moves the image centre by ``shift_px``: a
    turn by theta about the camera's y axis moves it by fx tan(theta) to the right, a turn by
    phi about x moves it by fy tan(phi) up (``focal_y_px`` default: ``focal_px``)."""
    fy = focal_px if focal_y_px is None else focal_y_px
    theta = math.atan2(float(shift_px[0]), focal_px)
    phi = -math.atan2(float(shift_px[1]), fy)
    return rot_y(theta) @ rot_x(phi)


def predict_pose(T_cw: np.ndarray, velocity: np.ndarray, decay: float,
                 R_image: np.ndarray | None = None) -> np.ndarray:
    """``exp(decay * log(velocity)) T``; with an image rotation, that rotation and no
    sideways (camera x, y) motion instead (PTAM's ``ApplyMotionModel``)."""
    step = scaled_motion(velocity, decay)
    if R_image is not None:
        step[:3, :3] = R_image
        step[:2, 3] = 0.0
    return step @ T_cw
