"""Robust pose refinement (eq. 3.23) and bundle adjustment (eq. 3.22) on synthetic scenes with
known answers: perturb, optimise, assert recovery."""

from __future__ import annotations

import numpy as np
import pytest

from monoexplore.slam.ba_worker import ProcessBundleAdjuster
from monoexplore.slam.bundle_adjust import BAProblem, bundle_adjust, jacobian_sparsity
from monoexplore.slam.config import SlamConfig
from monoexplore.slam.map import KeyFrame, SlamMap
from monoexplore.slam.map_optimiser import GlobalAdjustmentPolicy
from monoexplore.slam.mapper import MappingCore
from monoexplore.slam.pose_refine import projection_jacobian, refine_pose, tukey_weights
from monoexplore.slam.pyramid import PinholeCamera
from monoexplore.slam.se3 import camera_centre, rotation_angle, se3_exp, so3_exp
from monoexplore.slam.triangulation import (
    best_unique,
    best_unique_sparse,
    segment_candidates,
    segment_distances,
)

K = np.array([[400.0, 0.0, 320.0], [0.0, 400.0, 180.0], [0.0, 0.0, 1.0]])


def pose(yaw: float, centre) -> np.ndarray:
    """T_cw of a camera at ``centre`` turned by ``yaw`` about its y axis."""
    R = so3_exp(np.array([0.0, yaw, 0.0]))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ np.asarray(centre, float)
    return T


def project(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    Pc = X @ T[:3, :3].T + T[:3, 3]
    return Pc[:, :2] / Pc[:, 2:] * 400.0 + [320.0, 180.0]


def scene(seed: int, n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-1.5, 1.5, n), rng.uniform(3, 7, n)])


# --- pose refinement ---------------------------------------------------------------------------


def test_tukey_weights_vanish_beyond_the_cut() -> None:
    w = tukey_weights(np.array([0.0, 2.0, 4.685, 10.0]), 4.685)
    assert w[0] == 1.0 and 0 < w[1] < 1 and w[2] == 0.0 and w[3] == 0.0


def test_projection_jacobian_matches_finite_differences() -> None:
    T = pose(0.2, [0.1, -0.2, 0.3])
    X = scene(0, 5)
    Pc = X @ T[:3, :3].T + T[:3, 3]
    J = projection_jacobian(Pc, 400.0, 400.0)
    eps = 1e-6
    for k in range(6):
        xi = np.zeros(6)
        xi[k] = eps
        num = (project(se3_exp(xi) @ T, X) - project(se3_exp(-xi) @ T, X)) / (2 * eps)
        assert np.allclose(J[:, :, k], num, atol=1e-4)


def test_robust_refinement_rejects_injected_outliers() -> None:
    rng = np.random.default_rng(1)
    X = scene(1)
    T_true = pose(0.1, [0.2, 0.1, -0.3])
    z = project(T_true, X) + rng.normal(0, 0.5, (len(X), 2))
    bad = rng.random(len(X)) < 0.3
    z[bad] += rng.uniform(8, 40, (int(bad.sum()), 2)) * rng.choice([-1, 1], (int(bad.sum()), 2))
    T0 = se3_exp(np.array([0.05, -0.03, 0.04, 0.01, -0.02, 0.015])) @ T_true
    fit = refine_pose(T0, X, z, np.ones(len(X)), K)
    assert np.linalg.norm(camera_centre(fit.T_cw) - camera_centre(T_true)) < 0.01
    assert np.rad2deg(rotation_angle(fit.T_cw[:3, :3] @ T_true[:3, :3].T)) < 0.1
    assert not np.any(fit.inliers & bad)
    assert fit.inliers[~bad].mean() > 0.95
    # the same data without the robust weights is pulled away by the outliers
    plain = refine_pose(T0, X, z, np.ones(len(X)), K, tukey_c=1e6, max_error_px=1e6)
    assert np.linalg.norm(camera_centre(plain.T_cw) - camera_centre(T_true)) > 0.02


def test_refinement_survives_points_behind_the_camera() -> None:
    X = scene(2, 50)
    T = pose(0.0, [0, 0, 0])
    z = project(T, X)
    X = np.vstack([X, [[0.0, 0.0, -2.0]]])
    z = np.vstack([z, [[320.0, 180.0]]])
    fit = refine_pose(T, X, z, np.ones(len(X)), K)
    assert not fit.inliers[-1] and fit.inliers[:-1].all()
    assert np.allclose(fit.T_cw, T, atol=1e-6)


# --- bundle adjustment -------------------------------------------------------------------------


def ba_scene(seed: int, n_cams: int = 6, noise_px: float = 0.3):
    rng = np.random.default_rng(seed)
    X = scene(seed, 300)
    poses = np.array([pose(0.05 * i, [0.25 * i, 0.03 * np.sin(i), 0.0]) for i in range(n_cams)])
    cams, pts, px = [], [], []
    for i, T in enumerate(poses):
        seen = rng.random(len(X)) < 0.7
        cams.append(np.full(int(seen.sum()), i))
        pts.append(np.flatnonzero(seen))
        px.append(project(T, X[seen]) + rng.normal(0, noise_px, (int(seen.sum()), 2)))
    return X, poses, np.concatenate(cams), np.concatenate(pts), np.concatenate(px)


def perturbed_problem(seed: int) -> tuple[BAProblem, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed + 100)
    X, poses, cams, pts, px = ba_scene(seed)
    start = poses.copy()
    for i in range(2, len(poses)):  # two fixed cameras hold position, orientation and scale
        xi = np.concatenate([rng.normal(0, 0.03, 3), rng.normal(0, 0.01, 3)])
        start[i] = se3_exp(xi) @ poses[i]
    fixed = np.zeros(len(poses), bool)
    fixed[:2] = True
    pb = BAProblem(start, fixed, X + rng.normal(0, 0.1, X.shape), cams, pts, px,
                   np.ones(len(cams)), K)
    return pb, poses, X


def test_bundle_adjustment_recovers_a_perturbed_scene() -> None:
    pb, poses, X = perturbed_problem(seed=3)
    res = bundle_adjust(pb)
    assert res.cost_final < 0.05 * res.cost_initial
    assert np.median(res.residual) < 0.6  # the 0.3 px noise, in 2-D
    for T, T_true in zip(res.poses, poses, strict=True):
        assert np.linalg.norm(camera_centre(T) - camera_centre(T_true)) < 0.01
    assert np.median(np.linalg.norm(res.points - X, axis=1)) < 0.02
    assert np.array_equal(res.poses[:2], pb.poses[:2])  # fixed stay fixed


def test_bundle_adjustment_downweights_outliers() -> None:
    pb, _poses, X = perturbed_problem(seed=4)
    rng = np.random.default_rng(5)
    px = pb.obs_px.copy()
    bad = rng.random(len(px)) < 0.05
    px[bad] += rng.uniform(15, 40, (int(bad.sum()), 2))
    pb = BAProblem(pb.poses, pb.fixed, pb.points, pb.obs_cam, pb.obs_pt, px, pb.obs_sigma, K)
    res = bundle_adjust(pb)
    assert np.median(res.residual[bad]) > 10
    assert np.median(res.residual[~bad]) < 0.6
    assert np.median(np.linalg.norm(res.points - X, axis=1)) < 0.03


def test_bundle_adjustment_needs_a_fixed_keyframe() -> None:
    pb, _, _ = perturbed_problem(seed=6)
    free = BAProblem(pb.poses, np.zeros(len(pb.poses), bool), pb.points, pb.obs_cam, pb.obs_pt,
                     pb.obs_px, pb.obs_sigma, K)
    with pytest.raises(ValueError, match="fixed keyframe"):
        bundle_adjust(free)


def test_jacobian_sparsity_marks_exactly_camera_and_point_blocks() -> None:
    pb, _, _ = perturbed_problem(seed=7)
    free = np.flatnonzero(~pb.fixed)
    S = jacobian_sparsity(pb, free).toarray()
    m = 0
    for k in range(2):
        row = S[2 * m + k]
        cam = pb.obs_cam[m]
        expected = 3 + (6 if cam in free else 0)
        assert row.sum() == expected
        assert row[6 * len(free) + 3 * pb.obs_pt[m]: 6 * len(free) + 3 * pb.obs_pt[m] + 3].all()


def test_bundle_adjustment_stops_when_asked() -> None:
    pb, _, _ = perturbed_problem(seed=8)
    calls = []

    def abort() -> bool:
        calls.append(1)
        return True

    res = bundle_adjust(pb, should_abort=abort)
    assert res.aborted and len(calls) == 1
    full = bundle_adjust(pb)
    assert res.nfev < full.nfev and res.cost_final <= res.cost_initial


def test_worker_process_gives_the_in_process_answer() -> None:
    pb, _, _ = perturbed_problem(seed=9)
    worker = ProcessBundleAdjuster()
    try:
        remote = worker(pb)
        again = worker(pb)
    finally:
        worker.close()
    local = bundle_adjust(pb)
    assert np.allclose(remote.points, local.points, atol=1e-9)
    assert np.allclose(again.poses, local.poses, atol=1e-9)
    assert worker(pb).nfev == local.nfev  # closed: falls back to in-process


@pytest.mark.parametrize("max_restarts", [1, 0])
def test_a_killed_worker_is_restarted_then_given_up(max_restarts: int) -> None:
    """Issue 14: the worker killed mid-flight. The adjustment still gets its answer (in
    process), the worker is started again within ``max_restarts``, and past them every
    adjustment runs in-process; ``status()`` says which."""
    import os
    import signal

    pb, _, _ = perturbed_problem(seed=9)
    local = bundle_adjust(pb)
    worker = ProcessBundleAdjuster(max_restarts=max_restarts)
    try:
        first = worker.pid
        assert first is not None
        os.kill(first, signal.SIGKILL)
        assert np.allclose(worker(pb).points, local.points, atol=1e-9)
        st = worker.status()
        assert st["deaths"] == 1 and st["restarts"] == max_restarts
        assert st["in_process"] is (max_restarts == 0)
        if max_restarts:
            assert worker.pid not in (None, first)
            assert np.allclose(worker(pb).poses, local.poses, atol=1e-9)  # the new worker
            os.kill(worker.pid, signal.SIGKILL)
            worker(pb)
            assert worker.status() == {"worker": "bundle_adjustment", "deaths": 2,
                                       "restarts": 1, "in_process": True}
        assert worker.pid is None
    finally:
        worker.close()


# --- epipolar matching: the sparse candidate search equals the dense reference -----------------


@pytest.mark.parametrize("seed", range(5))
def test_sparse_epipolar_matching_equals_the_dense_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m, thr = 60, 400, 6.0
    e0 = rng.uniform(0, 640, (n, 2))
    e1 = e0 + rng.normal(0, 120, (n, 2))
    e1[:5] = e0[:5]  # point-like segments (ray along the baseline)
    q = rng.uniform(0, 640, (m, 2))
    q[:n] = e0 + rng.uniform(0, 1, (n, 1)) * (e1 - e0) + rng.normal(0, 2, (n, 2))  # on-band
    q[n:2 * n] = q[:n] + rng.normal(0, 2.0, (n, 2))  # rivals near the true match
    desc_a = rng.normal(size=(n, 16))
    desc_b = rng.normal(size=(m, 16))
    desc_b[:n] = desc_a + rng.normal(0, 0.2, (n, 16))
    desc_a /= np.linalg.norm(desc_a, axis=1, keepdims=True)
    desc_b /= np.linalg.norm(desc_b, axis=1, keepdims=True)
    dense = segment_distances(e0, e1, q)
    r, c, d = segment_candidates(e0, e1, q, thr)
    wr, wc = np.nonzero(dense <= thr)
    assert set(zip(r.tolist(), c.tolist(), strict=True)) == set(
        zip(wr.tolist(), wc.tolist(), strict=True))
    assert np.allclose(d, dense[r, c])
    scores = desc_a @ desc_b.T
    masked = np.where(dense <= thr, scores, -np.inf)
    want = best_unique(masked, q, 0.7, 3.0)
    got = best_unique_sparse(r, c, scores[r, c], n, q, 0.7, 3.0)
    assert np.array_equal(got, want)
    assert (want >= 0).sum() > n // 3  # the case exercises real matches, not only -1


# --- global adjustment when idle: not again once converged ------------------------------------


def test_global_adjustment_policy_waits_once_converged() -> None:
    pol = GlobalAdjustmentPolicy(converged_rel_reduction=1e-3, rerun_after_kf=5)
    stats = {"cost_initial": 100.0, "cost_final": 99.95, "aborted": 0.0}
    assert pol.converged(stats) and pol.converged(None)
    assert not pol.converged({**stats, "cost_final": 99.0})
    assert pol.due(converged=False, kf_since_global=1)
    assert not pol.due(converged=True, kf_since_global=4)
    assert pol.due(converged=True, kf_since_global=5)


def small_map(point_noise: float) -> SlamMap:
    """Three keyframes seeing 200 points exactly (plus ``point_noise`` on the points)."""
    rng = np.random.default_rng(11)
    X = scene(11, 200)
    smap = SlamMap()
    pid = smap.add_points(X + rng.normal(0, point_noise, X.shape), 0, np.zeros((200, 2)),
                          np.zeros(200, np.int64))
    for i in range(3):
        T = pose(0.05 * i, [0.3 * i, 0.0, 0.0])
        kf = KeyFrame(i, i, T, (np.zeros((4, 4), np.uint8),), None, np.zeros((2, 2)))
        kf.add_observations(pid, project(T, X), np.zeros(200, np.int64))
        smap.add_keyframe(kf)
    return smap


@pytest.mark.parametrize(("noise", "converged"), [(0.0, True), (0.05, False)])
def test_global_adjustment_marks_a_converged_map(noise: float, converged: bool) -> None:
    core = MappingCore(small_map(noise), PinholeCamera(640, 360, K), SlamConfig())
    core.anchor_id = 0
    core.global_ba_pending = True
    assert core.global_ba()
    assert not core.global_ba_pending and core.global_converged == converged
    assert core.global_stats[-1]["cost_final"] <= core.global_stats[-1]["cost_initial"]
    # what a new keyframe would set: pending again only if not converged
    assert core.global_policy.due(core.global_converged, 1) == (not converged)


def test_bundle_adjustment_with_every_keyframe_fixed_moves_only_points() -> None:
    pb, poses, X = perturbed_problem(seed=12)
    pb = BAProblem(poses, np.ones(len(poses), bool), pb.points, pb.obs_cam, pb.obs_pt,
                   pb.obs_px, pb.obs_sigma, K)
    res = bundle_adjust(pb)
    assert np.array_equal(res.poses, poses)
    # 0.3 px noise at 3-7 m over a 1.25 m baseline: depth sigma ~ z^2 / (f b) * 0.3 ~ 1.5 cm
    assert np.median(np.linalg.norm(res.points - X, axis=1)) < 0.03
    assert np.median(np.linalg.norm(pb.points - X, axis=1)) > 0.1  # from 0.1 m per axis
