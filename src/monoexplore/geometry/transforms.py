"""Rotations and rigid transforms (NumPy).

Conventions: rotation matrices act on column vectors, ``R_ab`` maps coordinates in frame b to
frame a; quaternions are (x, y, z, w) as in ROS; roll-pitch-yaw are the ZYX intrinsic angles of
thesis eq. 5.1/5.2 (``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``).
"""

from __future__ import annotations

import math

import numpy as np

# Body frame (x forward, y left, z up) -> camera optical frame (z forward, x right, y down).
# Columns are the camera axes expressed in the body frame.
R_BODY_CAM = np.array(
    [
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]
)


def to_body(v_map_xy, yaw: float) -> tuple[float, float]:
    """Rotate a map-frame horizontal vector into the body frame: (forward, left)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * v_map_xy[0] + s * v_map_xy[1], -s * v_map_xy[0] + c * v_map_xy[1]


def to_map(v_body_xy, yaw: float) -> tuple[float, float]:
    """Rotate a body-frame horizontal vector (forward, left) into the map frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * v_body_xy[0] - s * v_body_xy[1], s * v_body_xy[0] + c * v_body_xy[1]


def body_cam_transform(offset_body_m, pitch_down_rad: float = 0.0) -> np.ndarray:
    """``T_body_cam`` (4x4) of a front camera ``offset_body_m`` from the body centre, pitched
    down by ``pitch_down_rad`` (what a dataset's camera ``T_BS`` records)."""
    return make_T(body_cam_rotation(pitch_down_rad), np.asarray(offset_body_m, dtype=float))


def body_cam_rotation(pitch_down_rad: float = 0.0) -> np.ndarray:
    """``R_body_cam`` of a front camera pitched down by ``pitch_down_rad`` from level (the
    Tello's is ~12 deg down): a turn about the body's y (left) axis of the level camera's
    axes ``R_BODY_CAM``; exactly ``R_BODY_CAM`` at 0."""
    if pitch_down_rad == 0.0:
        return R_BODY_CAM
    return rot_y(pitch_down_rad) @ R_BODY_CAM


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles to a rotation matrix (world <- body)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rpy_to_matrix` (pitch clipped to +-90 deg)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return roll, pitch, yaw


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Thesis eq. 5.1, returned as ROS (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return (x, y, z, w)


def quat_to_rpy(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Thesis eq. 5.2, from ROS (x, y, z, w)."""
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix to a unit quaternion (x, y, z, w), w >= 0 (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def quat_to_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi) if isinstance(a, np.ndarray) else (
        math.pi - ((math.pi - a) % (2 * math.pi))
    )


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from rotation and translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply 4x4 transform to (N, 3) points."""
    pts = np.asarray(pts, dtype=float)
    return pts @ T[:3, :3].T + T[:3, 3]


def camera_pose_world(
    position: np.ndarray,
    roll: float,
    pitch: float,
    yaw: float,
    t_body_cam: np.ndarray | None = None,
    pitch_down_rad: float = 0.0,
) -> np.ndarray:
    """``T_world_cam`` (4x4) for a body at ``position`` with the given attitude.

    ``t_body_cam`` is the camera's offset in the body frame (default: at the body origin),
    ``pitch_down_rad`` its mount's pitch below level (:func:`body_cam_rotation`).
    """
    R_wb = rpy_to_matrix(roll, pitch, yaw)
    off = np.zeros(3) if t_body_cam is None else np.asarray(t_body_cam, dtype=float)
    return make_T(R_wb @ body_cam_rotation(pitch_down_rad),
                  np.asarray(position, dtype=float) + R_wb @ off)
