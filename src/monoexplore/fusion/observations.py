"""Observation models ``h(x)`` and their Jacobians ``H`` (thesis eq. 3.26-3.28).

Each ``h_*`` returns ``(z_pred, H, angular)`` where ``angular`` flags the components whose
innovation must be wrapped to (-pi, pi]. ``stack`` concatenates several into one update.

* ``h_body_velocity`` -- navdata optical-flow velocity: the map velocity rotated into the body
  frame by yaw, roll and pitch (``v_b = R(roll, pitch, yaw)^T v``), x/y (optionally z);
* ``h_heading_velocity`` -- the same rotated by yaw only (eq. 3.27's ``h_IMU`` rows 1-2);
* ``h_attitude`` -- navdata roll and pitch (gravity);
* ``h_navdata_yaw`` -- navdata yaw: map yaw plus its drifting offset (a nuisance state);
* ``h_height`` -- z (altimeter *changes* are turned into this by the caller);
* ``h_pose`` -- the SLAM pose in the map frame, eq. 3.27's ``h_PTAM``.
"""

from __future__ import annotations

import math

import numpy as np

from monoexplore.fusion.types import STATE_DIM, S

Observation = tuple[np.ndarray, np.ndarray, np.ndarray]


def _rows(*indices: int) -> np.ndarray:
    H = np.zeros((len(indices), STATE_DIM))
    H[np.arange(len(indices)), list(indices)] = 1.0
    return H


_H_ATT = _rows(S.ROLL, S.PITCH)
_H_YAW = _rows(S.YAW)
_H_NAV_YAW = _rows(S.YAW) + _rows(S.NAV_YAW_OFFSET)
_H_Z = _rows(S.Z)
_H_POSE = _rows(S.X, S.Y, S.Z, S.ROLL, S.PITCH, S.YAW)


def rotation_and_derivatives(roll: float, pitch: float, yaw: float) -> tuple[np.ndarray, ...]:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` and ``dR/droll, dR/dpitch, dR/dyaw``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    dRx = np.array([[0.0, 0, 0], [0, -sr, -cr], [0, cr, -sr]])
    dRy = np.array([[-sp, 0, cp], [0, 0.0, 0], [-cp, 0, -sp]])
    dRz = np.array([[-sy, -cy, 0], [cy, -sy, 0], [0, 0, 0.0]])
    RzRy = Rz @ Ry
    return RzRy @ Rx, RzRy @ dRx, Rz @ dRy @ Rx, dRz @ Ry @ Rx


def h_body_velocity(x: np.ndarray, with_vz: bool = False) -> Observation:
    """Navdata velocity in the (tilted) body frame: ``(R^T v)[:2]`` (or all 3 rows)."""
    R, dR_r, dR_p, dR_y = rotation_and_derivatives(x[S.ROLL], x[S.PITCH], x[S.YAW])
    v = x[S.VX : S.VZ + 1]
    m = 3 if with_vz else 2
    H = np.zeros((m, STATE_DIM))
    H[:, S.VX : S.VZ + 1] = R.T[:m]
    H[:, S.ROLL] = (dR_r.T @ v)[:m]
    H[:, S.PITCH] = (dR_p.T @ v)[:m]
    H[:, S.YAW] = (dR_y.T @ v)[:m]
    return (R.T @ v)[:m], H, np.zeros(m, dtype=bool)


def h_body_velocity_fast(x: np.ndarray, H: np.ndarray, row: int, with_vz: bool = False
                         ) -> tuple[float, ...]:
    """:func:`h_body_velocity` written out (same maths, ~10x fewer NumPy calls): fills rows
    ``row..`` of ``H`` in place and returns the predicted body velocities."""
    cr, sr = math.cos(x[S.ROLL]), math.sin(x[S.ROLL])
    cp, sp = math.cos(x[S.PITCH]), math.sin(x[S.PITCH])
    cy, sy = math.cos(x[S.YAW]), math.sin(x[S.YAW])
    vx, vy, vz = x[S.VX], x[S.VY], x[S.VZ]
    a, b = cy * sp * sr - sy * cr, sy * sp * sr + cy * cr  # R[0,1], R[1,1]
    c, d = cy * sp * cr + sy * sr, sy * sp * cr - cy * sr  # R[0,2], R[1,2]
    vb0 = cy * cp * vx + sy * cp * vy - sp * vz
    vb1 = a * vx + b * vy + cp * sr * vz
    vb2 = c * vx + d * vy + cp * cr * vz
    H[row, S.VX : S.VZ + 1] = (cy * cp, sy * cp, -sp)
    H[row, S.PITCH] = -cy * sp * vx - sy * sp * vy - cp * vz
    H[row, S.YAW] = -sy * cp * vx + cy * cp * vy
    H[row + 1, S.VX : S.VZ + 1] = (a, b, cp * sr)
    H[row + 1, S.ROLL] = vb2
    H[row + 1, S.PITCH] = cy * cp * sr * vx + sy * cp * sr * vy - sp * sr * vz
    H[row + 1, S.YAW] = -b * vx + a * vy
    if not with_vz:
        return vb0, vb1
    H[row + 2, S.VX : S.VZ + 1] = (c, d, cp * cr)
    H[row + 2, S.ROLL] = -vb1
    H[row + 2, S.PITCH] = cy * cp * cr * vx + sy * cp * cr * vy - sp * cr * vz
    H[row + 2, S.YAW] = -d * vx + c * vy
    return vb0, vb1, vb2


def h_heading_velocity(x: np.ndarray) -> Observation:
    """Map velocity rotated by yaw only (thesis eq. 3.27, ``h_IMU`` rows 1-2)."""
    c, s = math.cos(x[S.YAW]), math.sin(x[S.YAW])
    vx, vy = x[S.VX], x[S.VY]
    H = np.zeros((2, STATE_DIM))
    H[0, S.VX], H[0, S.VY], H[0, S.YAW] = c, s, -s * vx + c * vy
    H[1, S.VX], H[1, S.VY], H[1, S.YAW] = -s, c, -c * vx - s * vy
    return np.array([c * vx + s * vy, -s * vx + c * vy]), H, np.zeros(2, dtype=bool)


def h_attitude(x: np.ndarray) -> Observation:
    return x[[S.ROLL, S.PITCH]].copy(), _H_ATT, np.array([True, True])


def h_yaw(x: np.ndarray) -> Observation:
    return x[[S.YAW]].copy(), _H_YAW, np.array([True])


def h_navdata_yaw(x: np.ndarray) -> Observation:
    """Navdata yaw = map yaw + the drifting offset (state ``NAV_YAW_OFFSET``)."""
    return np.array([x[S.YAW] + x[S.NAV_YAW_OFFSET]]), _H_NAV_YAW, np.array([True])


def h_height(x: np.ndarray) -> Observation:
    return x[[S.Z]].copy(), _H_Z, np.array([False])


def h_pose(x: np.ndarray) -> Observation:
    """Thesis eq. 3.27 ``h_PTAM``: (x, y, z, roll, pitch, yaw)."""
    return (x[[S.X, S.Y, S.Z, S.ROLL, S.PITCH, S.YAW]].copy(), _H_POSE,
            np.array([False, False, False, True, True, True]))


def stack(*observations: Observation) -> Observation:
    """Concatenate several observations into one joint update."""
    z = np.concatenate([o[0] for o in observations])
    H = np.vstack([o[1] for o in observations])
    ang = np.concatenate([o[2] for o in observations])
    return z, H, ang
