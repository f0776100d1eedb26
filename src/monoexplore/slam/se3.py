"""Small Lie-group helpers for poses ``T_cw`` (world -> camera, PTAM's E_CW), vectorised.

A pose update is the left perturbation ``T <- exp(xi) T`` with ``xi = (rho, phi)``: translation
first, rotation vector second (thesis eq. 3.23 minimises over it).
"""

from __future__ import annotations

import numpy as np


def hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrices of vectors (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for rotation vectors (..., 3) -> rotation matrices (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = hat(phi)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0, np.sin(safe) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(safe)) / (safe * safe))
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> rotation vector (3,)."""
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-8:
        return 0.5 * w
    if np.pi - theta < 1e-2:
        # near pi the antisymmetric part w (2 sin(theta) a) is small and has lost digits: the
        # axis comes from the symmetric part, (R + R^T)/2 - cos I = (1 - cos) a a^T, through
        # its largest column, its sign from w, the angle from atan2 (arccos is flat here)
        B = 0.5 * (R + R.T) - cos * np.eye(3)
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / np.linalg.norm(B[:, k])
        if axis @ w < 0:
            axis = -axis
        return float(np.arctan2(0.5 * np.linalg.norm(w), cos)) * axis
    return theta / (2.0 * np.sin(theta)) * w


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """(rho, phi) -> 4x4 transform (first-order coupling: t = rho; fine for small updates)."""
    T = np.eye(4)
    T[:3, :3] = so3_exp(xi[3:6])
    T[:3, 3] = xi[:3]
    return T


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def camera_centre(T_cw: np.ndarray) -> np.ndarray:
    """Camera position in the world: ``-R^T t``."""
    return -T_cw[:3, :3].T @ T_cw[:3, 3]


def optical_axis(T_cw: np.ndarray) -> np.ndarray:
    """Viewing direction (camera z) in the world frame."""
    return T_cw[2, :3].copy()


def transform(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def scaled_motion(delta: np.ndarray, factor: float) -> np.ndarray:
    """``delta`` (4x4) raised to the power ``factor`` (rotation vector and translation scaled):
    PTAM's decaying velocity model."""
    out = np.eye(4)
    out[:3, :3] = so3_exp(factor * so3_log(delta[:3, :3]))
    out[:3, 3] = factor * delta[:3, 3]
    return out
