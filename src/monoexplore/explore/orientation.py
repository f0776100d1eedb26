"""Next target orientation (thesis §5.3.1): view improvement and the rotation direction.

Angles are integer degrees in 0..359, counter-clockwise from map x (so increasing the angle
is an ANTICLOCKWISE turn seen from above).
"""

from __future__ import annotations

import enum
import math

import numpy as np

from monoexplore.messages import Direction, Rotation


class OrientationKind(enum.StrEnum):
    GOOD = "good"  # Algorithm 5: one half of the view >= ratio x more occluded
    VALID = "valid"  # no good direction: the nearest direction that sees an obstacle
    KEEP = "keep"  # nothing seen from the target at all: keep the current heading


def angle_diff_deg(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """Smallest absolute angular difference |a - b| in degrees, in [0, 180]."""
    return np.abs((np.asarray(a) - b + 180.0) % 360.0 - 180.0)


def window_counts(valid: np.ndarray, half_window_deg: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 5's two counts for every alpha: valid directions with gamma in [-W, 0]
    (``count_l``: clockwise of alpha, i.e. the camera's right in our CCW-positive frame) and
    in [0, W] (``count_r``: anticlockwise, the camera's left). Circular; gamma = 0 is in both."""
    w = half_window_deg
    v = np.asarray(valid, dtype=np.int64)
    ext = np.concatenate([v[-w:], v, v[:w]])
    csum = np.concatenate([[0], np.cumsum(ext)])
    a = np.arange(360) + w  # index of alpha in ext
    count_l = csum[a + 1] - csum[a - w]
    count_r = csum[a + w + 1] - csum[a]
    return count_l, count_r


def good_orientations(valid: np.ndarray, half_window_deg: int, ratio: float) -> np.ndarray:
    """Algorithm 5 (intent): alpha is good if it is valid and one half of the window is at
    least ``ratio`` times more occluded than the other. (The printed loop tests the ratio
    inside the gamma loop, on partial counts, and divides by zero; we test the full window.)"""
    count_l, count_r = window_counts(valid, half_window_deg)
    left = (count_l > 0) & (count_l >= ratio * count_r)
    right = (count_r > 0) & (count_r >= ratio * count_l)
    return np.asarray(valid, dtype=bool) & (left | right)


def choose_orientation(
    valid: np.ndarray, good: np.ndarray, current_deg: float
) -> tuple[int, OrientationKind]:
    """Eq. 5.9 (intent): among good directions, the one with the smallest ``|alpha - psi|``.

    The thesis says 'greatest utility' with ``u = |alpha - psi|``, which would turn the drone
    as far as possible; its text (small orientation changes, Fig. 5.8) wants the nearest.
    """
    for mask, kind in ((good, OrientationKind.GOOD), (valid, OrientationKind.VALID)):
        angles = np.flatnonzero(mask)
        if len(angles):
            return int(angles[np.argmin(angle_diff_deg(angles, current_deg))]), kind
    return round(current_deg) % 360, OrientationKind.KEEP


def rotation_direction(features_on: np.ndarray, current_deg: int, target_deg: int) -> Rotation:
    """Algorithm 6 (getDirection): sweep both ways from the current to the target heading,
    counting the lines of sight with features; turn the way with the higher feature density
    (found / steps), the shorter way on a tie."""
    cur, dst = int(current_deg) % 360, int(target_deg) % 360
    n_ccw, n_cw = (dst - cur) % 360, (cur - dst) % 360
    if n_ccw == 0:
        return Rotation.ANTICLOCKWISE
    f = np.asarray(features_on, dtype=bool)
    dens_ccw = f[(cur + np.arange(n_ccw)) % 360].sum() / n_ccw
    dens_cw = f[(cur - np.arange(n_cw)) % 360].sum() / n_cw
    if dens_ccw != dens_cw:
        return Rotation.ANTICLOCKWISE if dens_ccw > dens_cw else Rotation.CLOCKWISE
    return Rotation.ANTICLOCKWISE if n_ccw <= n_cw else Rotation.CLOCKWISE


def translation_direction(
    x: float, y: float, yaw: float, tx: float, ty: float, half_angle_deg: float
) -> Direction:
    """FORWARD / BACKWARD / SHIFT from the move's bearing relative to the heading."""
    if math.hypot(tx - x, ty - y) < 1e-9:
        return Direction.FORWARD
    rel = float(angle_diff_deg(math.degrees(math.atan2(ty - y, tx - x)), math.degrees(yaw)))
    if rel <= half_angle_deg:
        return Direction.FORWARD
    if rel >= 180.0 - half_angle_deg:
        return Direction.BACKWARD
    return Direction.SHIFT


def frames_features(valid: np.ndarray, heading_deg: int, half_fov_deg: float) -> bool:
    """Whether any line of sight within the camera's field of view at ``heading`` sees one."""
    offs = np.arange(-math.floor(half_fov_deg), math.floor(half_fov_deg) + 1)
    return bool(np.asarray(valid, dtype=bool)[(heading_deg + offs) % 360].any())


def fallback_orientation(
    valid: np.ndarray, current_deg: float, offset_deg: float, half_fov_deg: float
) -> int:
    """Fixed-circle orientation: current + pi/4, or current - pi/4 when +pi/4 frames no known
    feature. (The thesis reads 'when it frames any known features'; tracking needs features,
    so we take the opposite reading.)"""
    plus = round(current_deg + offset_deg) % 360
    minus = round(current_deg - offset_deg) % 360
    if frames_features(valid, plus, half_fov_deg) or not frames_features(
        valid, minus, half_fov_deg
    ):
        return plus
    return minus
