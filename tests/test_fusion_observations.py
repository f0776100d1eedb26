"""Observation models (eq. 3.27) and their Jacobians (eq. 3.28)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.fusion.observations import (
    h_attitude,
    h_body_velocity,
    h_body_velocity_fast,
    h_heading_velocity,
    h_height,
    h_navdata_yaw,
    h_pose,
    h_yaw,
    stack,
)
from monoexplore.fusion.types import STATE_DIM, S
from monoexplore.geometry.transforms import rot_z, rpy_to_matrix

states = st.lists(st.floats(-1.5, 1.5), min_size=STATE_DIM, max_size=STATE_DIM).map(np.array)


def _numeric_jacobian(h, x: np.ndarray) -> np.ndarray:
    eps = 1e-6
    return np.column_stack(
        [(h(x + eps * e)[0] - h(x - eps * e)[0]) / (2 * eps) for e in np.eye(STATE_DIM)]
    )


@given(states)
def test_every_jacobian_matches_finite_differences(x: np.ndarray) -> None:
    for h in (h_attitude, h_yaw, h_navdata_yaw, h_height, h_pose, h_heading_velocity,
              h_body_velocity, lambda v: h_body_velocity(v, with_vz=True)):
        assert np.allclose(h(x)[1], _numeric_jacobian(h, x), atol=1e-7), h


@given(states, st.booleans())
def test_fast_body_velocity_equals_the_reference(x: np.ndarray, with_vz: bool) -> None:
    z, H, _ = h_body_velocity(x, with_vz)
    H2 = np.zeros((5, STATE_DIM))
    z2 = h_body_velocity_fast(x, H2, 1, with_vz)
    assert np.allclose(z, z2, atol=1e-14)
    assert np.allclose(H, H2[1 : 1 + len(z)], atol=1e-14)
    assert not H2[0].any()


@given(states)
def test_body_velocity_is_the_map_velocity_seen_from_the_body(x: np.ndarray) -> None:
    v_map = x[S.VX : S.VZ + 1]
    v_body = rpy_to_matrix(x[S.ROLL], x[S.PITCH], x[S.YAW]).T @ v_map
    assert np.allclose(h_body_velocity(x, True)[0], v_body)
    assert np.allclose(h_heading_velocity(x)[0], (rot_z(x[S.YAW]).T @ v_map)[:2])


def test_angular_components_are_flagged_for_wrapping() -> None:
    x = np.zeros(STATE_DIM)
    assert list(h_pose(x)[2]) == [False, False, False, True, True, True]
    _, H, ang = stack(h_attitude(x), h_height(x), h_navdata_yaw(x))
    assert list(ang) == [True, True, False, True] and H.shape == (4, STATE_DIM)


def test_navdata_yaw_sees_the_offset() -> None:
    x = np.zeros(STATE_DIM)
    x[S.YAW], x[S.NAV_YAW_OFFSET] = 0.4, -1.0
    assert math.isclose(h_navdata_yaw(x)[0][0], -0.6)
