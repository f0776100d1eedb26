"""The command-driven motion model: sign conventions, equilibria, analytic Jacobian."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.fusion.config import MotionModelParams, ProcessNoise
from monoexplore.fusion.motion_model import (
    clip_command,
    jacob_f,
    jacob_tilt_force,
    motion_model,
    process_noise,
    process_noise_fast,
    tilt_force,
)
from monoexplore.fusion.types import STATE_DIM, S
from monoexplore.geometry.transforms import rpy_to_matrix

P = MotionModelParams()
angle = st.floats(-0.6, 0.6)


def _run(u: np.ndarray, seconds: float, x0: np.ndarray | None = None) -> np.ndarray:
    x = np.zeros(STATE_DIM) if x0 is None else x0.copy()
    for _ in range(int(seconds / 0.005)):
        x = motion_model(x, clip_command(u, P), 0.005, P)
    return x


def test_forward_command_pitches_nose_down_and_flies_forward() -> None:
    x = _run(np.array([0.5, 0, 0, 0]), 3.0)
    assert x[S.PITCH] > 0 and x[S.VX] > 0 and x[S.X] > 0
    assert abs(x[S.Y]) < 1e-9 and abs(x[S.ROLL]) < 1e-12


def test_left_command_rolls_negative_and_flies_left() -> None:
    x = _run(np.array([0, 0.5, 0, 0]), 3.0)
    assert x[S.ROLL] < 0 and x[S.VY] > 0 and x[S.Y] > 0


def test_commands_are_tilts_in_the_body_frame() -> None:
    """Facing +y (yaw 90 deg), a forward command moves the drone along +y of the map."""
    x0 = np.zeros(STATE_DIM)
    x0[S.YAW] = math.pi / 2
    x = _run(np.array([0.5, 0, 0, 0]), 2.0, x0)
    assert x[S.VY] > 0.5 and abs(x[S.VX]) < 1e-6


def test_equilibria_match_the_constants() -> None:
    """After many time constants: tilt = c4 u, v = c2 sin(tilt), vz = c8 u, yaw rate = c6 u."""
    x = _run(np.array([0.3, 0, 0.5, 0]), 25.0)
    assert math.isclose(x[S.PITCH], P.c4 * 0.3, rel_tol=1e-6)
    assert math.isclose(x[S.VX], P.c2 * math.sin(P.c4 * 0.3), rel_tol=1e-6)
    assert math.isclose(x[S.VZ], P.c8 * 0.5, rel_tol=1e-6)
    spin = _run(np.array([0, 0, 0, -0.4]), 5.0)
    assert math.isclose(spin[S.YAW_RATE], P.c6 * -0.4, rel_tol=1e-6)
    down = _run(np.array([0, 0, -0.5, 0]), 25.0)
    assert math.isclose(down[S.VZ], -P.c8 * P.descent_factor * 0.5, rel_tol=1e-6)


def test_tilt_commands_are_clipped_to_the_tum_limit() -> None:
    c = clip_command(np.array([2.0, -0.9, 3.0, -4.0]), P)
    assert np.allclose(c, [P.tilt_command_limit, -P.tilt_command_limit, 1.0, -1.0])


@given(angle, angle, st.floats(-math.pi, math.pi))
def test_tilt_force_is_the_horizontal_thrust_direction(r: float, p: float, y: float) -> None:
    thrust = rpy_to_matrix(r, p, y) @ np.array([0.0, 0.0, 1.0])
    assert np.allclose(tilt_force(r, p, y), thrust[:2], atol=1e-12)
    eps = 1e-6
    num = np.column_stack([
        (np.array(tilt_force(*(np.array([r, p, y]) + eps * e)))
         - np.array(tilt_force(*(np.array([r, p, y]) - eps * e)))) / (2 * eps)
        for e in np.eye(3)
    ])
    assert np.allclose(jacob_tilt_force(r, p, y), num, atol=1e-8)


@given(st.lists(st.floats(-2.0, 2.0), min_size=STATE_DIM, max_size=STATE_DIM),
       st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4), st.floats(0.001, 0.05))
def test_jacobian_matches_finite_differences(xs: list[float], us: list[float], dt: float) -> None:
    x, u = np.array(xs), clip_command(np.array(us), P)
    x[S.YAW] = math.remainder(x[S.YAW], 2 * math.pi) * 0.9  # stay clear of the wrap
    x[S.NAV_YAW_OFFSET] *= 0.5
    eps = 1e-6
    num = np.column_stack([
        (motion_model(x + eps * e, u, dt, P) - motion_model(x - eps * e, u, dt, P)) / (2 * eps)
        for e in np.eye(STATE_DIM)
    ])
    assert np.allclose(jacob_f(x, dt, P), num, atol=1e-6)


@given(st.floats(1e-4, 0.2))
def test_fast_process_noise_equals_the_reference(dt: float) -> None:
    q = ProcessNoise()
    assert np.allclose(process_noise_fast(dt, q), process_noise(dt, q), rtol=1e-9, atol=1e-15)


def test_process_noise_is_symmetric_positive_definite() -> None:
    Q = process_noise(0.01, ProcessNoise())
    assert np.allclose(Q, Q.T)
    assert np.all(np.linalg.eigvalsh(Q) > 0)
