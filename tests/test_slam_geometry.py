"""Two-view geometry, Lie-group helpers and trajectory alignment on synthetic correspondences
with exact answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.eval.trajectory import associate, ate_rmse, read_tum, umeyama, write_tum
from monoexplore.geometry.transforms import invert_T as invert
from monoexplore.slam.se3 import rotation_angle, scaled_motion, so3_exp, so3_log
from monoexplore.slam.two_view import (
    parallax_angles,
    relative_pose,
    select_decomposition,
    triangulate,
)

F = 400.0  # focal length used to express pixel noise in normalised units

vec3 = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


def two_view_scene(seed: int, n: int = 300, noise_px: float = 0.5, outliers: float = 0.1):
    """Points 2-6 m in front of view 1, a second view 0.3 m to the side and turned 5 deg."""
    rng = np.random.default_rng(seed)
    X1 = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.2, 1.2, n), rng.uniform(2, 6, n)])
    R = so3_exp(np.array([0.01, np.deg2rad(5.0), -0.02]))
    t = np.array([-0.3, 0.02, 0.05])
    X2 = X1 @ R.T + t
    x1 = X1[:, :2] / X1[:, 2:] + rng.normal(0, noise_px / F, (n, 2))
    x2 = X2[:, :2] / X2[:, 2:] + rng.normal(0, noise_px / F, (n, 2))
    bad = rng.random(n) < outliers
    x2[bad] += rng.uniform(-0.1, 0.1, (int(bad.sum()), 2))  # tens of pixels off
    return X1, R, t, x1, x2, bad


def test_two_view_recovers_known_relative_pose() -> None:
    X1, R, t, x1, x2, bad = two_view_scene(seed=1)
    rel = relative_pose(x1, x2, threshold=1.0 / F, min_angle_rad=np.deg2rad(0.5))
    assert rel is not None
    assert np.rad2deg(rotation_angle(rel.R @ R.T)) < 0.3
    cos_t = rel.t @ (t / np.linalg.norm(t))
    assert np.rad2deg(np.arccos(min(cos_t, 1.0))) < 2.0
    # outliers off their epipolar line rejected (one displaced along it cannot be), inliers kept
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    l2 = np.column_stack([x1, np.ones(len(x1))]) @ (tx @ R).T
    d = np.abs((np.column_stack([x2, np.ones(len(x2))]) * l2).sum(1)) / np.hypot(l2[:, 0], l2[:, 1])
    assert not np.any(rel.inliers & bad & (d * F > 3.0))
    assert rel.inliers[~bad].mean() > 0.9
    # structure up to the unknown scale |t|
    s = np.linalg.norm(t)
    err = np.linalg.norm(rel.points[rel.inliers] * s - X1[rel.inliers], axis=1)
    assert np.median(err / X1[rel.inliers, 2]) < 0.02


def test_decomposition_picks_the_one_physical_solution() -> None:
    X1, R, t, *_ = two_view_scene(seed=2, noise_px=0.0, outliers=0.0)
    X2 = X1 @ R.T + t
    x1, x2 = X1[:, :2] / X1[:, 2:], X2[:, :2] / X2[:, 2:]
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    E = tx @ R  # eq. 3.14 with X2 = R X1 + t
    R_est, t_est, X, front = select_decomposition(E, x1, x2)
    assert front.all()
    assert np.allclose(R_est, R, atol=1e-8)
    assert np.allclose(t_est / np.linalg.norm(t_est), t / np.linalg.norm(t), atol=1e-8)
    assert np.allclose(X * np.linalg.norm(t), X1, atol=1e-6)


def test_pure_rotation_shows_no_parallax() -> None:
    rng = np.random.default_rng(3)
    X1 = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(-1, 1, 50), rng.uniform(2, 6, 50)])
    R = so3_exp(np.array([0.0, 0.3, 0.05]))
    X2 = X1 @ R.T
    x1, x2 = X1[:, :2] / X1[:, 2:], X2[:, :2] / X2[:, 2:]
    assert np.max(parallax_angles(R, x1, x2)) < 1e-6  # arccos near 1: ~sqrt(eps)
    X2t = X1 @ R.T + np.array([0.5, 0.0, 0.0])
    assert np.median(parallax_angles(R, x1, X2t[:, :2] / X2t[:, 2:])) > np.deg2rad(3)


def test_too_few_correspondences_give_no_pose() -> None:
    x = np.zeros((4, 2))
    assert relative_pose(x, x, 1e-3) is None


def test_triangulation_is_exact_without_noise() -> None:
    X1, R, t, *_ = two_view_scene(seed=4, noise_px=0.0, outliers=0.0)
    T2 = np.eye(4)
    T2[:3, :3], T2[:3, 3] = R, t
    X2 = X1 @ R.T + t
    X = triangulate(np.eye(4), T2, X1[:, :2] / X1[:, 2:], X2[:, :2] / X2[:, 2:])
    assert np.allclose(X, X1, atol=1e-8)


@given(vec3)
def test_so3_log_inverts_exp(v: np.ndarray) -> None:
    if np.linalg.norm(v) > np.pi - 1e-3:
        v = v / np.linalg.norm(v) * (np.pi - 1e-3)
    R = so3_exp(v)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.allclose(so3_exp(so3_log(R)), R, atol=1e-9)


@given(vec3, st.floats(1e-6, 0.02))
def test_so3_log_matches_scipy_up_to_and_near_pi(v: np.ndarray, short: float) -> None:
    """Against a library reference (SciPy's ``Rotation.as_rotvec``), over every angle and
    especially within 0.02 rad of pi, where the antisymmetric part has lost its digits (a
    rotation of pi - 1e-3 came back 1.5e-9 off before the symmetric-part branch)."""
    from scipy.spatial.transform import Rotation

    n = np.linalg.norm(v)
    if n < 1e-6:
        return
    for angle in (min(n, np.pi - 1e-3), np.pi - short):
        phi = v / n * angle
        R = Rotation.from_rotvec(phi).as_matrix()
        assert np.allclose(so3_log(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
        assert np.allclose(so3_exp(so3_log(R)), R, atol=1e-12)
    R_pi = Rotation.from_rotvec(v / n * np.pi).as_matrix()  # at pi itself the sign is free
    assert np.allclose(so3_exp(so3_log(R_pi)), R_pi, atol=1e-12)


@given(vec3, st.floats(0.0, 1.0))
def test_scaled_motion_interpolates_rotation_angle(v: np.ndarray, f: float) -> None:
    v = v / max(np.linalg.norm(v), 1e-9) * min(np.linalg.norm(v), 3.0)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = so3_exp(v), v
    out = scaled_motion(T, f)
    assert rotation_angle(out[:3, :3]) == pytest.approx(f * np.linalg.norm(v), abs=1e-7)
    assert np.allclose(out[:3, 3], f * v)


@given(vec3, vec3, st.floats(0.2, 5.0))
def test_umeyama_recovers_a_similarity(rv: np.ndarray, t: np.ndarray, s: float) -> None:
    rng = np.random.default_rng(0)
    src = rng.normal(size=(30, 3))
    R = so3_exp(rv)
    dst = s * src @ R.T + t
    al = umeyama(src, dst)
    assert al.scale == pytest.approx(s, rel=1e-9)
    assert np.allclose(al.R, R, atol=1e-9)
    assert np.allclose(al.apply(src), dst, atol=1e-8)
    rmse, _ = ate_rmse(src, dst)
    assert rmse < 1e-8


def test_umeyama_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="N, 3"):
        umeyama(np.zeros((5, 2)), np.zeros((5, 2)))


def test_tum_round_trip(tmp_path) -> None:
    stamps = np.array([1_000_000_000, 1_033_333_333, 1_066_666_667])
    poses = np.array([np.eye(4) for _ in stamps])
    for k, T in enumerate(poses):
        T[:3, :3] = so3_exp(np.array([0.1 * k, -0.2, 0.3]))
        T[:3, 3] = [k, 2 * k, -k]
    write_tum(tmp_path / "t.tum", stamps, poses)
    s2, p2 = read_tum(tmp_path / "t.tum")
    assert np.array_equal(s2, stamps)
    assert np.allclose(p2, poses, atol=1e-6)
    i, j = associate(stamps + 5, stamps, max_dt_ns=10)
    assert list(i) == [0, 1, 2] and list(j) == [0, 1, 2]
    assert np.allclose(invert(invert(poses[1])), poses[1])
