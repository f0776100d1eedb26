"""The analytic bundle-adjustment Jacobian (eq. 3.22) against SciPy's finite differences, on
small synthetic scenes, at the start and away from it (non-zero rotation updates)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize._numdiff import approx_derivative  # what least_squares uses

from monoexplore.slam.bundle_adjust import (
    BAProblem,
    _unpack,
    jacobian_layout,
    jacobian_sparsity,
    reprojection_jacobian,
    reprojection_residuals,
    so3_left_jacobian,
)
from monoexplore.slam.se3 import so3_exp

K = np.array([[400.0, 0.0, 320.0], [0.0, 380.0, 180.0], [0.0, 0.0, 1.0]])


def small_problem(seed: int, n_cams: int = 4, n_pts: int = 25) -> BAProblem:
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-2, 2, n_pts), rng.uniform(-1, 1, n_pts),
                         rng.uniform(3, 6, n_pts)])
    poses = np.tile(np.eye(4), (n_cams, 1, 1))
    for i in range(n_cams):
        R = so3_exp(rng.normal(0, 0.1, 3))
        poses[i, :3, :3], poses[i, :3, 3] = R, -R @ np.array([0.3 * i, 0.05 * i, 0.0])
    cams, pts = np.meshgrid(np.arange(n_cams), np.arange(n_pts), indexing="ij")
    keep = rng.random(cams.size) < 0.8
    cams, pts = cams.ravel()[keep], pts.ravel()[keep]
    px = rng.uniform([0, 0], [640, 360], (len(cams), 2))
    sigma = 2.0 ** rng.integers(0, 4, len(cams))
    fixed = np.zeros(n_cams, bool)
    fixed[0] = True
    return BAProblem(poses, fixed, X, cams, pts, px, sigma, K)


def residual_fun(pb: BAProblem, free: np.ndarray, sw: np.ndarray):
    def fun(x: np.ndarray) -> np.ndarray:
        Rt, X = _unpack(x, pb, free)
        return (reprojection_residuals(Rt, X, pb) * sw[:, None]).ravel()
    return fun


def start_vector(pb: BAProblem, free: np.ndarray, rng: np.random.Generator,
                 step: float) -> np.ndarray:
    d = rng.normal(0, step, 6 * len(free))
    return np.concatenate([d, pb.points.ravel() + rng.normal(0, step, pb.points.size)])


def assert_jacobians_agree(pb: BAProblem, x: np.ndarray, sw: np.ndarray) -> None:
    free = np.flatnonzero(~pb.fixed)
    J = reprojection_jacobian(x, pb, free, jacobian_layout(pb, free), sw).toarray()
    num = approx_derivative(residual_fun(pb, free, sw), x, method="3-point", abs_step=1e-6)
    scale = np.abs(num).max()
    assert np.abs(J - num).max() < 1e-6 * scale


@pytest.mark.parametrize("step", [0.0, 0.05, 0.3])
def test_analytic_jacobian_matches_finite_differences(step: float) -> None:
    pb = small_problem(seed=1)
    rng = np.random.default_rng(2)
    free = np.flatnonzero(~pb.fixed)
    sw = rng.uniform(0.2, 1.0, len(pb.obs_cam))
    assert_jacobians_agree(pb, start_vector(pb, free, rng, step), sw)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n_fixed=st.integers(1, 3))
def test_analytic_jacobian_with_any_gauge(seed: int, n_fixed: int) -> None:
    pb = small_problem(seed, n_cams=4, n_pts=12)
    fixed = np.zeros(len(pb.poses), bool)
    fixed[np.random.default_rng(seed).permutation(len(fixed))[:n_fixed]] = True
    pb = BAProblem(pb.poses, fixed, pb.points, pb.obs_cam, pb.obs_pt, pb.obs_px,
                   pb.obs_sigma, K)
    free = np.flatnonzero(~pb.fixed)
    x = start_vector(pb, free, np.random.default_rng(seed + 1), 0.1)
    assert_jacobians_agree(pb, x, np.ones(len(pb.obs_cam)))


def test_layout_matches_the_sparsity_pattern_and_is_canonical() -> None:
    pb = small_problem(seed=3)
    free = np.flatnonzero(~pb.fixed)
    lay = jacobian_layout(pb, free)
    J = reprojection_jacobian(start_vector(pb, free, np.random.default_rng(4), 0.1), pb, free,
                              lay, np.ones(len(pb.obs_cam)))
    assert J.has_canonical_format
    S = jacobian_sparsity(pb, free)
    assert np.array_equal(J.indices, S.indices) and np.array_equal(J.indptr, S.indptr)
    # a fixed camera's observations carry only the point's 3 columns
    rows = 2 * np.flatnonzero(pb.obs_cam == 0)
    assert (np.diff(S.indptr)[rows] == 3).all()


def test_left_jacobian_is_the_derivative_of_exp() -> None:
    rng = np.random.default_rng(5)
    for phi in (rng.normal(0, 1.0, 3), np.array([1e-7, -2e-7, 0.0]), np.zeros(3)):
        d = 1e-6 * rng.normal(size=3)
        lhs = so3_exp(phi + d)
        rhs = so3_exp(so3_left_jacobian(phi) @ d) @ so3_exp(phi)
        assert np.abs(lhs - rhs).max() < 1e-10


def test_points_behind_a_camera_get_a_finite_jacobian() -> None:
    pb = small_problem(seed=6)
    pts = pb.points.copy()
    pts[0] = [0.0, 0.0, -2.0]
    pb = BAProblem(pb.poses, pb.fixed, pts, pb.obs_cam, pb.obs_pt, pb.obs_px, pb.obs_sigma, K)
    free = np.flatnonzero(~pb.fixed)
    x = np.concatenate([np.zeros(6 * len(free)), pts.ravel()])
    J = reprojection_jacobian(x, pb, free, jacobian_layout(pb, free), np.ones(len(pb.obs_cam)))
    assert np.isfinite(J.data).all()
