"""The command-driven AR.Drone motion model (tum_ardrone's form) for the EKF prediction.

State (thesis eq. 3.25, map frame): ``x = (x, y, z, vx, vy, vz, roll, pitch, yaw, yaw_rate)``;
command ``u = (u_x, u_y, u_z, u_yaw)`` = :class:`~monoexplore.messages.CmdVel` (forward tilt,
leftward tilt, climb, counter-clockwise yaw rate), each clipped to [-1, 1].

Continuous-time model (constants c1..c8 in :class:`~monoexplore.fusion.config.MotionModelParams`)::

    roll'     = c3 (c4 (-u_y) - roll)          left tilt = negative roll (x fwd, y left, z up)
    pitch'    = c3 (c4   u_x  - pitch)          forward tilt = positive pitch
    yaw_rate' = c5 (c6 u_yaw - yaw_rate)
    v_xy'     = c1 (c2 f_xy(roll, pitch, yaw) - v_xy)     f = horizontal part of R e_z
    v_z'      = c7 (c8 k u_z - v_z)             k = descent_factor if u_z < 0 else 1
    p'        = v,  yaw' = yaw_rate

discretised with an explicit Euler step (eq. 3.25: ``x_k = x_{k-1} + dt * xdot_{k-1}``).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from monoexplore.fusion.config import MotionModelParams, ProcessNoise
from monoexplore.fusion.types import STATE_DIM, S
from monoexplore.geometry.transforms import wrap_angle

_EYE = np.eye(STATE_DIM)


def clip_command(u: np.ndarray, p: MotionModelParams) -> np.ndarray:
    """Clip to [-1, 1], then the tilt commands to +-``tilt_command_limit`` (tum_ardrone)."""
    c = np.clip(np.asarray(u, dtype=float), -1.0, 1.0)
    c[:2] = np.clip(c[:2], -p.tilt_command_limit, p.tilt_command_limit)
    return c


def tilt_force(roll: float, pitch: float, yaw: float) -> tuple[float, float]:
    """Horizontal direction of the thrust, ``(R_wb e_z)_xy`` with ``R = Rz Ry Rx``."""
    cr, sr = math.cos(roll), math.sin(roll)
    sp = math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return cy * sp * cr + sy * sr, sy * sp * cr - cy * sr


def jacob_tilt_force(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """2x3 Jacobian of :func:`tilt_force` with respect to (roll, pitch, yaw)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [-cy * sp * sr + sy * cr, cy * cp * cr, -sy * sp * cr + cy * sr],
            [-sy * sp * sr - cy * cr, sy * cp * cr, cy * sp * cr + sy * sr],
        ]
    )


def state_derivative(x: np.ndarray, u: np.ndarray, p: MotionModelParams) -> np.ndarray:
    """``xdot = f_c(x, u)`` of the model above (``u`` already clipped)."""
    roll, pitch, yaw = x[S.ROLL], x[S.PITCH], x[S.YAW]
    fx, fy = tilt_force(roll, pitch, yaw)
    k = p.descent_factor if u[2] < 0 else 1.0
    xd = np.empty(STATE_DIM)
    xd[0:3] = x[3:6]
    xd[S.VX] = p.c1 * (p.c2 * fx - x[S.VX])
    xd[S.VY] = p.c1 * (p.c2 * fy - x[S.VY])
    xd[S.VZ] = p.c7 * (p.c8 * k * u[2] - x[S.VZ])
    xd[S.ROLL] = p.c3 * (p.c4 * -u[1] - roll)
    xd[S.PITCH] = p.c3 * (p.c4 * u[0] - pitch)
    xd[S.YAW] = x[S.YAW_RATE]
    xd[S.YAW_RATE] = p.c5 * (p.c6 * u[3] - x[S.YAW_RATE])
    xd[S.NAV_YAW_OFFSET] = 0.0  # a random walk: all in the process noise
    return xd


def wrap_yaw(x: np.ndarray) -> np.ndarray:
    """Keep yaw and the navdata yaw offset in (-pi, pi] (in place; returns ``x``)."""
    x[S.YAW] = wrap_angle(x[S.YAW])
    x[S.NAV_YAW_OFFSET] = wrap_angle(x[S.NAV_YAW_OFFSET])
    return x


def motion_model(x: np.ndarray, u: np.ndarray, dt: float, p: MotionModelParams) -> np.ndarray:
    """Thesis eq. 3.24/3.25 without noise: one Euler step of length ``dt`` seconds."""
    return wrap_yaw(x + dt * state_derivative(x, u, p))


def jacob_f(x: np.ndarray, dt: float, p: MotionModelParams) -> np.ndarray:
    """Eq. 3.28: ``F = d motion_model / dx`` (does not depend on the command)."""
    F = _EYE.copy()
    F[S.X, S.VX] = F[S.Y, S.VY] = F[S.Z, S.VZ] = dt
    F[S.VX, S.VX] = F[S.VY, S.VY] = 1.0 - dt * p.c1
    F[S.VX : S.VY + 1, S.ROLL : S.YAW + 1] = (dt * p.c1 * p.c2) * jacob_tilt_force(
        x[S.ROLL], x[S.PITCH], x[S.YAW]
    )
    F[S.VZ, S.VZ] = 1.0 - dt * p.c7
    F[S.ROLL, S.ROLL] = F[S.PITCH, S.PITCH] = 1.0 - dt * p.c3
    F[S.YAW, S.YAW_RATE] = dt
    F[S.YAW_RATE, S.YAW_RATE] = 1.0 - dt * p.c5
    return F


def _pv_block(sigma: float, dt: float) -> np.ndarray:
    """Discretised white-acceleration noise of a (position, velocity) pair."""
    q = sigma * sigma
    return q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])


def process_noise(dt: float, n: ProcessNoise) -> np.ndarray:
    """``Q_k`` of eq. 3.29: white acceleration on x/y/z and yaw, white rate on roll/pitch.

    Reference implementation; :func:`process_noise_fast` evaluates the same polynomial in dt.
    """
    Q = np.zeros((STATE_DIM, STATE_DIM))
    for pos, vel, sigma in ((S.X, S.VX, n.accel_xy_mps2), (S.Y, S.VY, n.accel_xy_mps2),
                            (S.Z, S.VZ, n.accel_z_mps2), (S.YAW, S.YAW_RATE, n.yaw_accel_radps2)):
        Q[np.ix_((pos, vel), (pos, vel))] = _pv_block(sigma, dt)
    Q[S.ROLL, S.ROLL] = Q[S.PITCH, S.PITCH] = n.attitude_rate_radps**2 * dt
    Q[S.NAV_YAW_OFFSET, S.NAV_YAW_OFFSET] = n.navdata_yaw_drift_rad_per_sqrt_s**2 * dt
    return Q


@functools.lru_cache(maxsize=32)
def _q_coefficients(n: ProcessNoise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Q(dt) = dt A1 + dt^2 A2 + dt^3 A3`` (read off the reference at dt = 1, 2, 3)."""
    q1, q2, q3 = (process_noise(float(d), n) for d in (1, 2, 3))
    # solve the Vandermonde system for the three coefficient matrices
    V = np.array([[1.0, 1.0, 1.0], [2.0, 4.0, 8.0], [3.0, 9.0, 27.0]])
    A = np.linalg.solve(V, np.stack([q1.ravel(), q2.ravel(), q3.ravel()]))
    return tuple(a.reshape(STATE_DIM, STATE_DIM) for a in A)  # type: ignore[return-value]


def process_noise_fast(dt: float, n: ProcessNoise) -> np.ndarray:
    A1, A2, A3 = _q_coefficients(n)
    return dt * (A1 + dt * (A2 + dt * A3))
