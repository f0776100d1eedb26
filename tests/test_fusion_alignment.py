"""SLAM frame -> map frame similarity: round trips, rescale about a fixed point, rotation
averaging, and the body/camera pose conversions."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.fusion.alignment import (
    Similarity,
    align_rotation,
    align_translation,
    body_pose_from_camera,
    camera_pose_from_state,
    is_rigid_transform,
    project_to_so3,
)
from monoexplore.geometry.transforms import (
    R_BODY_CAM,
    body_cam_rotation,
    camera_pose_world,
    make_T,
    rot_x,
    rot_y,
    rot_z,
    rpy_to_matrix,
)

vec3 = st.lists(st.floats(-5, 5), min_size=3, max_size=3).map(np.array)
angles = st.tuples(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7), st.floats(-3.1, 3.1))
scales = st.floats(0.05, 20.0)


def _sim(a: tuple[float, float, float], s: float, t: np.ndarray) -> Similarity:
    return Similarity(s, rpy_to_matrix(*a), t)


@given(angles, scales, vec3, st.lists(vec3, min_size=1, max_size=5))
def test_apply_and_inverse_round_trip(a, s, t, pts) -> None:
    G = _sim(a, s, t)
    P = np.array(pts)
    assert np.allclose(G.inverse_apply(G.apply(P)), P, atol=1e-9)


@given(angles, scales, vec3, scales, vec3, st.lists(vec3, min_size=1, max_size=5))
def test_rescale_holds_the_fixed_point_and_scales_about_it(a, s, t, s_new, f, pts) -> None:
    """The grid rule of thesis §5.2.4: every map point moves to f + (s'/s)(p - f)."""
    G = _sim(a, s, t)
    G2 = G.rescaled_about(s_new, f)
    assert np.allclose(G2.apply(G.inverse_apply(f)), f, atol=1e-8)
    P_slam = np.array(pts)
    expected = f + (s_new / s) * (G.apply(P_slam) - f)
    assert np.allclose(G2.apply(P_slam), expected, atol=1e-8)


@given(angles, vec3, st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3))
def test_body_and_camera_poses_round_trip(a, p, offset) -> None:
    t_bc = np.array(offset)
    T = camera_pose_from_state(*a, p, t_bc)
    assert is_rigid_transform(T)
    pose = body_pose_from_camera(T, t_bc)
    assert np.allclose(pose[:3], p, atol=1e-9)
    assert np.allclose(rpy_to_matrix(*pose[3:]), rpy_to_matrix(*a), atol=1e-9)


@given(angles, vec3, st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3),
       st.floats(-0.5, 0.5))
def test_body_and_camera_poses_round_trip_on_a_pitched_mount(a, p, offset, pitch) -> None:
    """(issue 15) A camera mounted ``pitch`` below level (the Tello's 12 deg) round-trips
    through the same body pose; read with the level mount instead, the body's attitude is
    off by exactly that pitch."""
    t_bc, R_bc = np.array(offset), body_cam_rotation(pitch)
    T = camera_pose_from_state(*a, p, t_bc, R_bc)
    assert is_rigid_transform(T)
    pose = body_pose_from_camera(T, t_bc, R_bc)
    assert np.allclose(pose[:3], p, atol=1e-9)
    assert np.allclose(rpy_to_matrix(*pose[3:]), rpy_to_matrix(*a), atol=1e-9)
    level = body_pose_from_camera(T, t_bc)
    R_err = rpy_to_matrix(*a).T @ rpy_to_matrix(*level[3:])
    assert np.allclose(R_err, rot_y(pitch), atol=1e-9)


def test_the_mount_rotation_is_the_level_one_at_zero_and_looks_down_when_pitched() -> None:
    assert body_cam_rotation(0.0) is R_BODY_CAM
    R = body_cam_rotation(np.radians(12.0))
    assert np.allclose(R[:, 2], [np.cos(np.radians(12.0)), 0.0, -np.sin(np.radians(12.0))])
    assert np.allclose(R[:, 0], R_BODY_CAM[:, 0])  # the image's x axis: still body right
    T = camera_pose_world(np.zeros(3), 0.0, 0.0, 0.0, None, np.radians(12.0))
    assert np.allclose(T[:3, :3], R)


def test_camera_looks_along_body_x() -> None:
    T = camera_pose_from_state(0.0, 0.0, np.pi / 2, np.zeros(3), np.array([0.12, 0.0, 0.0]))
    assert np.allclose(T[:3, 2], [0.0, 1.0, 0.0])  # optical axis = body forward = map +y
    assert np.allclose(T[:3, 3], [0.0, 0.12, 0.0])


def test_rotation_alignment_averages_noisy_frames() -> None:
    rng = np.random.default_rng(5)
    R_true = rot_z(0.7) @ rot_x(-0.3)
    R_map, R_slam = [], []
    for _ in range(40):
        Rm = rpy_to_matrix(*rng.uniform(-0.3, 0.3, 3))
        noise = rot_z(rng.normal(0, 0.01)) @ rot_y(rng.normal(0, 0.01)) @ rot_x(rng.normal(0, 0.01))
        R_map.append(Rm @ noise)
        R_slam.append(R_true.T @ Rm)
    R = align_rotation(R_map, R_slam)
    angle = np.arccos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1))
    assert angle < np.radians(0.5)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0


def test_translation_alignment_is_exact_without_noise() -> None:
    G = _sim((0.1, -0.2, 1.0), 2.5, np.array([1.0, -2.0, 0.5]))
    P_slam = np.random.default_rng(6).normal(size=(10, 3))
    t = align_translation(G.apply(P_slam), P_slam, G.scale, G.R)
    assert np.allclose(t, G.t)


def test_projection_fixes_a_reflection() -> None:
    R = project_to_so3(np.diag([1.0, 1.0, -1.0]) * 0.9)
    assert np.linalg.det(R) > 0


def test_rigid_transform_check_rejects_bad_poses() -> None:
    good = make_T(rot_z(0.3), np.array([1.0, 2.0, 3.0]))
    assert is_rigid_transform(good)
    nan = good.copy()
    nan[0, 3] = np.nan
    scaled = good.copy()
    scaled[:3, :3] *= 2.0
    mirrored = good.copy()
    mirrored[:3, 0] *= -1.0
    for bad in (nan, scaled, mirrored, np.eye(3)):
        assert not is_rigid_transform(bad)
