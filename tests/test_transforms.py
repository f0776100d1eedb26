import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.geometry import transforms as tf

angle = st.floats(-math.pi + 1e-3, math.pi - 1e-3)
pitch = st.floats(-math.pi / 2 + 1e-2, math.pi / 2 - 1e-2)


@given(angle, pitch, angle)
def test_rpy_matrix_round_trip(r: float, p: float, y: float) -> None:
    R = tf.rpy_to_matrix(r, p, y)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(tf.matrix_to_rpy(R), (r, p, y), atol=1e-9)


@given(angle, pitch, angle)
def test_quaternion_eq_5_1_and_5_2_are_inverse(r: float, p: float, y: float) -> None:
    q = tf.rpy_to_quat(r, p, y)
    assert np.isclose(np.linalg.norm(q), 1.0)
    assert np.allclose(tf.quat_to_rpy(q), (r, p, y), atol=1e-9)
    R = tf.rpy_to_matrix(r, p, y)
    assert np.allclose(tf.quat_to_matrix(q), R, atol=1e-12)
    q2 = tf.matrix_to_quat(R)
    assert np.isclose(abs(np.dot(q, q2)), 1.0, atol=1e-9)


def test_camera_axes_follow_design_frames() -> None:
    # Looking along world +y (yaw 90 deg): optical z is world +y, optical x (right) is world +x,
    # optical y (down) is world -z.
    T = tf.camera_pose_world(np.array([1.0, 2.0, 1.5]), 0.0, 0.0, math.pi / 2)
    R = T[:3, :3]
    assert np.allclose(R[:, 2], [0, 1, 0], atol=1e-12)
    assert np.allclose(R[:, 0], [1, 0, 0], atol=1e-12)
    assert np.allclose(R[:, 1], [0, 0, -1], atol=1e-12)
    assert np.allclose(T[:3, 3], [1.0, 2.0, 1.5])


@given(st.floats(-20, 20))
def test_wrap_angle(a: float) -> None:
    w = tf.wrap_angle(a)
    assert -math.pi < w <= math.pi + 1e-12
    assert np.isclose(math.cos(w), math.cos(a), atol=1e-9)
    assert np.isclose(math.sin(w), math.sin(a), atol=1e-9)


def test_invert_and_transform_points() -> None:
    T = tf.make_T(tf.rpy_to_matrix(0.1, -0.2, 0.7), np.array([1.0, -2.0, 0.5]))
    pts = np.random.default_rng(0).normal(size=(10, 3))
    back = tf.transform_points(tf.invert_T(T), tf.transform_points(T, pts))
    assert np.allclose(back, pts)
