"""The extended Kalman filter over eq. 3.25's joint state (thesis eq. 3.29 and 3.30).

Pure functions on ``(x, P)``; the stateful bookkeeping (time, baselines, queues) lives in
:mod:`monoexplore.fusion.core` and :mod:`monoexplore.fusion.estimator`.
"""

from __future__ import annotations

import numpy as np

from monoexplore.errors import SensorError
from monoexplore.fusion.config import MotionModelParams, ProcessNoise
from monoexplore.fusion.motion_model import jacob_f, motion_model, process_noise_fast, wrap_yaw
from monoexplore.fusion.types import STATE_DIM
from monoexplore.geometry.transforms import wrap_angle

_I = np.eye(STATE_DIM)


def ekf_predict(
    x: np.ndarray, P: np.ndarray, u: np.ndarray, dt: float, p: MotionModelParams,
    q: ProcessNoise,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3.29: ``x = f(x, u)``, ``P = F P F^T + Q`` for one step of ``dt`` seconds."""
    F = jacob_f(x, dt, p)
    return motion_model(x, u, dt, p), F @ P @ F.T + process_noise_fast(dt, q)


def wrap_innovation(y: np.ndarray, angular: np.ndarray) -> np.ndarray:
    """Wrap the angular components of an innovation to (-pi, pi] (in place)."""
    for k in np.flatnonzero(angular):
        y[k] = wrap_angle(y[k])
    return y


def ekf_update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, z_pred: np.ndarray, H: np.ndarray,
    r_var: np.ndarray, angular: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Eq. 3.30 with a diagonal measurement covariance ``R = diag(r_var)``.

    Returns the updated ``(x, P)`` and the normalised innovation squared ``y^T S^-1 y``.
    The covariance uses Joseph's form, which stays symmetric positive definite.
    """
    y = wrap_innovation(np.asarray(z, dtype=float) - z_pred, angular)
    PHt = P @ H.T
    S = H @ PHt
    S.flat[:: len(r_var) + 1] += r_var
    try:
        sol = np.linalg.solve(S, np.column_stack((PHt.T, y)))  # [S^-1 H P | S^-1 y]
    except np.linalg.LinAlgError as exc:
        raise SensorError(f"innovation covariance is singular: {S}") from exc
    K = sol[:, :-1].T
    x_new = wrap_yaw(x + K @ y)
    A = _I - K @ H
    P_new = A @ P @ A.T + (K * r_var) @ K.T
    return x_new, P_new, float(y @ sol[:, -1])
