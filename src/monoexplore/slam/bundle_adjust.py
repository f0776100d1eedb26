"""Bundle adjustment (thesis eq. 3.22) with SciPy's ``least_squares`` (trust-region reflective,
analytic sparse Jacobian, LSMR sub-problems) and Tukey's biweight as the robust loss.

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
from monoexplore.slam.se3 import hat, so3_exp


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
    Pc = (P[:, :, :3] @ X[pb.obs_pt][:, :, None])[:, :, 0] + P[:, :, 3]
    z = np.where(Pc[:, 2] > 1e-9, Pc[:, 2], 1e-9)
    uv = Pc[:, :2] / z[:, None] * np.diag(pb.K)[:2] + pb.K[:2, 2]
    return (uv - pb.obs_px) / pb.obs_sigma[:, None]


def so3_left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3), (..., 3) -> (..., 3, 3): ``exp(phi + d) ~ exp(J_l(phi) d) exp(phi)``,
    ``J_l = I + (1 - cos t) / t^2 [phi]x + (t - sin t) / t^3 [phi]x^2`` with ``t = |phi|``."""
    phi = np.asarray(phi, dtype=float)
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    W = hat(phi)
    small = theta < 1e-5
    safe = np.where(small, 1.0, theta)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (safe - np.sin(safe)) / safe**3)
    return np.eye(3) + b * W + c * (W @ W)


@dataclass(frozen=True)
class JacobianLayout:
    """CSR structure of the BA Jacobian: observation m owns rows 2m, 2m+1, each holding its
    camera's 6 columns (if the camera is free) then its point's 3 (so columns are sorted)."""

    indices: np.ndarray  # (nnz,) column of each stored entry
    indptr: np.ndarray  # (2M + 1,)
    mask: np.ndarray  # (M, 2, 9) which entries of the per-observation [2x6 | 2x3] are stored
    shape: tuple[int, int]


def jacobian_layout(pb: BAProblem, free: np.ndarray) -> JacobianLayout:
    """Which parameters each residual depends on: its camera's 6 (if free) and point's 3."""
    m, nf = len(pb.obs_cam), len(free)
    col_of_cam = np.full(len(pb.poses), -1)
    col_of_cam[free] = 6 * np.arange(nf)
    cam_cols = col_of_cam[pb.obs_cam]
    cols = np.concatenate([cam_cols[:, None] + np.arange(6),
                           6 * nf + 3 * pb.obs_pt[:, None] + np.arange(3)], axis=1)
    mask = np.ones((m, 9), bool)
    mask[:, :6] = (cam_cols >= 0)[:, None]
    mask2 = np.broadcast_to(mask[:, None, :], (m, 2, 9))
    indices = np.broadcast_to(cols[:, None, :], (m, 2, 9))[mask2]
    indptr = np.concatenate([[0], np.cumsum(mask2.sum(axis=2).ravel())])
    return JacobianLayout(indices, indptr, np.ascontiguousarray(mask2),
                          (2 * m, 6 * nf + 3 * len(pb.points)))


def jacobian_sparsity(pb: BAProblem, free: np.ndarray) -> sp.csr_matrix:
    """The Jacobian's sparsity pattern as a 0/1 matrix (see :func:`jacobian_layout`)."""
    lay = jacobian_layout(pb, free)
    return sp.csr_matrix((np.ones(len(lay.indices), np.int8), lay.indices, lay.indptr),
                         shape=lay.shape)


def reprojection_blocks(Rt: np.ndarray, X: np.ndarray, phi: np.ndarray,
                        pb: BAProblem) -> np.ndarray:
    """Per observation the derivatives (M, 2, 9) of the normalised error of eq. 3.22 by its
    camera's update ``(phi, dt)`` (``R = exp(phi) R_0``, ``t = t_0 + dt``; 2x6) and by its point
    (2x3): ``A = d pi / d P_c``, ``dP_c/dphi = -[R X]x J_l(phi)``, ``dP_c/dt = I``,
    ``dP_c/dX = R``. ``phi`` (K, 3) is each camera's current rotation update."""
    P = Rt[pb.obs_cam]
    R = P[:, :, :3]
    Y = (R @ X[pb.obs_pt][:, :, None])[:, :, 0]
    Pc = Y + P[:, :, 3]
    front = Pc[:, 2] > 1e-9
    iz = 1.0 / np.where(front, Pc[:, 2], 1e-9)
    fx, fy = pb.K[0, 0], pb.K[1, 1]
    A = np.zeros((len(Pc), 2, 3))
    A[:, 0, 0], A[:, 1, 1] = fx * iz, fy * iz
    A[:, 0, 2] = np.where(front, -fx * Pc[:, 0] * iz * iz, 0.0)  # depth clamped: no slope
    A[:, 1, 2] = np.where(front, -fy * Pc[:, 1] * iz * iz, 0.0)
    A /= pb.obs_sigma[:, None, None]
    dphi = -hat(Y) @ so3_left_jacobian(phi)[pb.obs_cam]
    return np.concatenate([A @ dphi, A, A @ R], axis=2)


def reprojection_jacobian(x: np.ndarray, pb: BAProblem, free: np.ndarray,
                          layout: JacobianLayout, sw: np.ndarray) -> sp.csr_matrix:
    """Jacobian (2M, 6F + 3P) of the weighted residuals ``sw * e`` at ``x``, assembled as CSR
    from :func:`reprojection_blocks` (no finite differences)."""
    Rt, X = _unpack(x, pb, free)
    phi = np.zeros((len(pb.poses), 3))
    phi[free] = x[: 6 * len(free)].reshape(-1, 6)[:, :3]
    return assemble(reprojection_blocks(Rt, X, phi, pb) * sw[:, None, None], layout)


def assemble(B: np.ndarray, layout: JacobianLayout) -> sp.csr_matrix:
    """The CSR Jacobian from the per-observation blocks (M, 2, 9)."""
    return sp.csr_matrix((B[layout.mask], layout.indices, layout.indptr), shape=layout.shape)


def block_sums(H: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """``out[k] = sum of H[m] over index[m] == k`` for blocks H (M, a, b), via one sparse
    product (``np.add.at`` is ~10x slower)."""
    G = sp.csr_matrix((np.ones(len(index)), (index, np.arange(len(index)))), shape=(n, len(H)))
    return (G @ H.reshape(len(H), int(np.prod(H.shape[1:])))).reshape(n, *H.shape[1:])


def inverse_cholesky_t(H: np.ndarray, ridge_frac: float = 1e-2) -> np.ndarray:
    """``W = L^-T`` (N, n, n) with ``L L^T = H + ridge_frac * mean(diag H) I`` (so
    ``W^T H W ~ I``). The ridge bounds how far ``W`` stretches a weakly seen direction (the
    depth of a point with one effective observation): without it, trust-region steps run
    along such directions and the solver needed 2x more evaluations on the outlier test."""
    n = H.shape[-1]
    ridge = ridge_frac * np.trace(H, axis1=1, axis2=2)[:, None, None] / n + 1e-12
    L = np.linalg.cholesky(H + ridge * np.eye(n))
    return np.swapaxes(np.linalg.inv(L), 1, 2)


@dataclass(frozen=True)
class Whitening:
    """The change of variables ``x = x_0 + W y``, ``W`` block-diagonal: per free camera (F, 6, 6)
    and per point (P, 3, 3) the inverse Cholesky factor of its block of ``J^T J`` at ``x_0``.
    Every diagonal block of the normal equations in ``y`` is then the identity: the
    block-Jacobi preconditioner that LSMR lacks with a diagonal ``x_scale`` (a point seen from
    a short baseline has a 3x3 block far from diagonal; LSMR needed ~10x more iterations)."""

    x0: np.ndarray
    Wc: np.ndarray
    Wp: np.ndarray

    def to_x(self, y: np.ndarray) -> np.ndarray:
        n6 = 6 * len(self.Wc)
        yc = (self.Wc @ y[:n6].reshape(-1, 6, 1)).ravel()
        yp = (self.Wp @ y[n6:].reshape(-1, 3, 1)).ravel()
        return self.x0 + np.concatenate([yc, yp])

    def per_observation(self, cam: np.ndarray, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``W`` of each observation's camera (any if fixed) and point, for :meth:`apply`."""
        Wc = self.Wc[cam] if len(self.Wc) else np.zeros((len(cam), 6, 6))
        return Wc, self.Wp[pt]

    @staticmethod
    def apply(B: np.ndarray, Wc_obs: np.ndarray, Wp_obs: np.ndarray) -> np.ndarray:
        """The blocks of ``J W`` from those of ``J``."""
        out = np.empty_like(B)
        out[:, :, :6] = B[:, :, :6] @ Wc_obs
        out[:, :, 6:] = B[:, :, 6:] @ Wp_obs
        return out


def block_whitening(x0: np.ndarray, B: np.ndarray, cam: np.ndarray, has_cam: np.ndarray,
                    pb: BAProblem, n_free: int) -> Whitening:
    """:class:`Whitening` at ``x0`` from the Jacobian blocks ``B`` (M, 2, 9) there."""
    Bc, Bp = B[has_cam, :, :6], B[:, :, 6:]
    Hc = block_sums(np.swapaxes(Bc, 1, 2) @ Bc, cam[has_cam], n_free)
    Hp = block_sums(np.swapaxes(Bp, 1, 2) @ Bp, pb.obs_pt, len(pb.points))
    return Whitening(x0, inverse_cholesky_t(Hc), inverse_cholesky_t(Hp))


class _Round:
    """One re-weighting round of :func:`bundle_adjust`: residuals and Jacobian of the weighted
    problem with the weights ``sw`` fixed, in whitened variables ``y`` (``y = 0`` is ``x0``)."""

    def __init__(self, pb: BAProblem, free: np.ndarray, layout: JacobianLayout,
                 x0: np.ndarray, sw: np.ndarray, pause: Callable[[], None] | None) -> None:
        self.pb, self.free, self.layout, self.sw, self.pause = pb, free, layout, sw, pause
        cam_of = np.full(len(pb.poses), -1)
        cam_of[free] = np.arange(len(free))
        self.cam = cam_of[pb.obs_cam]
        self.has_cam = self.cam >= 0
        self.cam[~self.has_cam] = 0
        self.white = block_whitening(x0, self.blocks(x0), self.cam, self.has_cam, pb, len(free))
        self.W_obs = self.white.per_observation(self.cam, pb.obs_pt)

    def blocks(self, x: np.ndarray) -> np.ndarray:
        Rt, X = _unpack(x, self.pb, self.free)
        phi = np.zeros((len(self.pb.poses), 3))
        phi[self.free] = x[: 6 * len(self.free)].reshape(-1, 6)[:, :3]
        return reprojection_blocks(Rt, X, phi, self.pb) * self.sw[:, None, None]

    def fun(self, y: np.ndarray) -> np.ndarray:
        if self.pause is not None:
            self.pause()
        Rt, X = _unpack(self.white.to_x(y), self.pb, self.free)
        return (reprojection_residuals(Rt, X, self.pb) * self.sw[:, None]).ravel()

    def jac(self, y: np.ndarray) -> sp.csr_matrix:
        B = Whitening.apply(self.blocks(self.white.to_x(y)), *self.W_obs)
        return assemble(B, self.layout)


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
    problem (TRF, analytic sparse Jacobian, LSMR on block-whitened variables, see
    :class:`Whitening`); three rounds are enough for the weights to settle. ``pause()`` is
    called before every evaluation (the mapping thread uses it to give way to the tracker)."""
    if not pb.fixed.any():
        raise ValueError("bundle adjustment needs at least one fixed keyframe (gauge)")
    free = np.flatnonzero(~pb.fixed)
    x = np.concatenate([np.zeros(6 * len(free)), pb.points.ravel()])
    layout = jacobian_layout(pb, free)
    aborted = [False]

    def callback(intermediate_result: object) -> None:
        if should_abort is not None and should_abort():
            aborted[0] = True
            raise StopIteration

    def norms(x: np.ndarray) -> np.ndarray:
        Rt, X = _unpack(x, pb, free)
        return np.linalg.norm(reprojection_residuals(Rt, X, pb), axis=1)

    r0 = norms(x)
    c_eff = robust_c * robust_scale(r0, 1.0)
    cost0, nfev = tukey_cost(r0, c_eff), 0
    for _ in range(rounds):
        r = norms(x)
        sw = np.sqrt(tukey_weights(r, robust_c * robust_scale(r, 1.0)))
        rnd = _Round(pb, free, layout, x, sw, pause)
        # whitened steps are in residual units: a first trust radius of |f| admits the
        # Gauss-Newton step (SciPy starts from |y_0 / x_scale| = 0 -> 1, far too timid here)
        radius = max(float(np.linalg.norm(sw * r)), 1.0)
        res = least_squares(rnd.fun, np.zeros_like(x), jac=rnd.jac, method="trf", x_scale=radius,
                            tr_solver="lsmr", max_nfev=max_nfev, callback=callback,
                            ftol=1e-6, xtol=1e-8)
        x, nfev = rnd.white.to_x(res.x), nfev + int(res.nfev)
        if aborted[0]:
            break
    Rt, X = _unpack(x, pb, free)
    poses = np.tile(np.eye(4), (len(pb.poses), 1, 1))
    poses[:, :3, :] = Rt
    r = norms(x)
    return BAResult(poses, X, r, cost0, tukey_cost(r, c_eff), nfev, aborted[0])


def tukey_cost(r: np.ndarray, c: float) -> float:
    """Tukey's biweight ``sum c^2/6 (1 - (1 - (r/c)^2)^3)`` (clipped at ``c^2/6``)."""
    u = np.clip(1.0 - (r / c) ** 2, 0.0, None)
    return float((c * c / 6.0 * (1.0 - u**3)).sum())
