"""Bundle adjustment (thesis eq. 3.22) with SciPy's ``least_squares`` (trust-region reflective,
sparse finite-difference Jacobian via ``jac_sparsity``, LSMR sub-problems) and Tukey's biweight
as the robust loss.

``{mu_2..mu_N, p'_1..p'_M} = argmin sum_i sum_{j in S_i} Obj(|e_ij| / sigma_ij, sigma_T)``
over the free keyframe poses and the points; the fixed keyframes hold the gauge (and, in a
local adjustment, the keyframes outside the window that see the same points).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares

from monoexplore.slam.pose_refine import robust_scale, tukey_weights
from monoexplore.slam.se3 import so3_exp


@dataclass(frozen=True)
class BAProblem:
    poses: np.ndarray  # (K, 4, 4) T_cw
    fixed: np.ndarray  # (K,) bool
    points: np.ndarray  # (P, 3)
    obs_cam: np.ndarray  # (M,) index into poses
    obs_pt: np.ndarray  # (M,) index into points
    obs_px: np.ndarray  # (M, 2)
    obs_sigma: np.ndarray  # (M,) pixels
    K: np.ndarray


@dataclass(frozen=True)
class BAResult:
    poses: np.ndarray
    points: np.ndarray
    residual: np.ndarray  # (M,) |e| / sigma after the adjustment
    cost_initial: float
    cost_final: float
    nfev: int
    aborted: bool


def _unpack(x: np.ndarray, pb: BAProblem, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nf = len(free)
    d = x[: 6 * nf].reshape(nf, 6)
    R = pb.poses[:, :3, :3].copy()
    t = pb.poses[:, :3, 3].copy()
    R[free] = so3_exp(d[:, :3]) @ R[free]
    t[free] = t[free] + d[:, 3:]
    return np.concatenate([R, t[:, :, None]], axis=2), x[6 * nf:].reshape(-1, 3)


def reprojection_residuals(Rt: np.ndarray, X: np.ndarray, pb: BAProblem) -> np.ndarray:
    """(M, 2) normalised errors ``(project(T_i, X_j) - z_ij) / sigma_ij``."""
    P = Rt[pb.obs_cam]
    Pc = np.einsum("mij,mj->mi", P[:, :, :3], X[pb.obs_pt]) + P[:, :, 3]
    z = np.where(Pc[:, 2] > 1e-9, Pc[:, 2], 1e-9)
    uv = Pc[:, :2] / z[:, None] * np.diag(pb.K)[:2] + pb.K[:2, 2]
    return (uv - pb.obs_px) / pb.obs_sigma[:, None]


def jacobian_sparsity(pb: BAProblem, free: np.ndarray) -> sp.csr_matrix:
    """Which parameters each residual depends on: its camera's 6 (if free) and point's 3."""
    m = len(pb.obs_cam)
    col_of_cam = np.full(len(pb.poses), -1)
    col_of_cam[free] = 6 * np.arange(len(free))
    rows, cols = [], []
    r2 = 2 * np.arange(m)
    cam_cols = col_of_cam[pb.obs_cam]
    has = cam_cols >= 0
    for k in range(2):
        for c in range(6):
            rows.append(r2[has] + k)
            cols.append(cam_cols[has] + c)
        for c in range(3):
            rows.append(r2 + k)
            cols.append(6 * len(free) + 3 * pb.obs_pt + c)
    rows_a, cols_a = np.concatenate(rows), np.concatenate(cols)
    shape = (2 * m, 6 * len(free) + 3 * len(pb.points))
    return sp.csr_matrix((np.ones(len(rows_a), np.int8), (rows_a, cols_a)), shape=shape)


def bundle_adjust(
    pb: BAProblem,
    robust_c: float = 4.685,
    max_nfev: int = 30,
    should_abort: Callable[[], bool] | None = None,
    rounds: int = 3,
    pause: Callable[[], None] | None = None,
) -> BAResult:
    """Eq. 3.22 over the free poses and all points; stops early if ``should_abort()``.

    Tukey's biweight is applied to the per-observation error norm by re-weighting: each round
    fixes the weights ``w_ij = Tukey(|e_ij| / (sigma_ij sigma_T))`` (``sigma_T`` the robust
    scale of the current errors, as PTAM) and lets ``least_squares`` solve the weighted
    problem; three rounds are enough for the weights to settle. ``pause()`` is called before
    every evaluation (the mapping thread uses it to give way to the tracker)."""
    if not pb.fixed.any():
        raise ValueError("bundle adjustment needs at least one fixed keyframe (gauge)")
    free = np.flatnonzero(~pb.fixed)
    x = np.concatenate([np.zeros(6 * len(free)), pb.points.ravel()])
    sparsity = jacobian_sparsity(pb, free)
    aborted = [False]

    def callback(intermediate_result: object) -> None:
        if should_abort is not None and should_abort():
            aborted[0] = True
            raise StopIteration

    def norms(x: np.ndarray) -> np.ndarray:
        Rt, X = _unpack(x, pb, free)
        return np.linalg.norm(reprojection_residuals(Rt, X, pb), axis=1)

    def robust_cost(r: np.ndarray, c: float) -> float:
        u = np.clip(1.0 - (r / c) ** 2, 0.0, None)
        return float((c * c / 6.0 * (1.0 - u**3)).sum())

    r0 = norms(x)
    c_eff = robust_c * robust_scale(r0, 1.0)
    cost0, nfev = robust_cost(r0, c_eff), 0
    for _ in range(rounds):
        r = norms(x)
        sw = np.sqrt(tukey_weights(r, robust_c * robust_scale(r, 1.0)))

        def fun(x: np.ndarray, sw: np.ndarray = sw) -> np.ndarray:
            if pause is not None:
                pause()
            Rt, X = _unpack(x, pb, free)
            return (reprojection_residuals(Rt, X, pb) * sw[:, None]).ravel()

        res = least_squares(fun, x, jac_sparsity=sparsity, method="trf", x_scale="jac",
                            max_nfev=max_nfev, callback=callback, ftol=1e-6, xtol=1e-8)
        x, nfev = res.x, nfev + int(res.nfev)
        if aborted[0]:
            break
    Rt, X = _unpack(x, pb, free)
    poses = np.tile(np.eye(4), (len(pb.poses), 1, 1))
    poses[:, :3, :] = Rt
    r = norms(x)
    return BAResult(poses, X, r, cost0, robust_cost(r, c_eff), nfev, aborted[0])
