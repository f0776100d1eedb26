"""Robust camera pose refinement (thesis eq. 3.23): iteratively re-weighted Gauss-Newton on the
reprojection error with Tukey's biweight, 6 DoF, vectorised over all measurements.

``mu' = argmin_mu sum_j Obj(|e_j| / sigma_j, sigma_T)``: ``e_j`` the pixel error of point j,
``sigma_j = 2**level`` its measurement noise, ``sigma_T`` the robust scale (1.4826 x median,
floored), ``Obj`` Tukey's biweight (weights ``(1 - (r/c)^2)^2`` inside ``c``, 0 outside).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class PoseFit:
    T_cw: np.ndarray
    inliers: np.ndarray  # (N,) bool
    residual_px: np.ndarray  # (N,) |e_j| in level-0 pixels
    sigma: float  # final robust scale, in measurement sigmas
    iterations: int


def tukey_weights(r: np.ndarray, c: float) -> np.ndarray:
    """Tukey biweight IRLS weights for normalised residuals ``r``."""
    u = r / c
    return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)


def robust_scale(r: np.ndarray, floor: float) -> float:
    """``1.4826 * median(|r|)``, never below ``floor`` (PTAM's Tukey sigma)."""
    if len(r) == 0:
        return floor
    return max(MAD_TO_SIGMA * float(np.median(r)), floor)


def projection_jacobian(Pc: np.ndarray, fx: float, fy: float) -> np.ndarray:
    """d(pixel)/d(xi) (N, 2, 6) of a camera-frame point under ``T <- exp(xi) T``, xi=(rho, phi)."""
    x, y, z = Pc[:, 0], Pc[:, 1], Pc[:, 2]
    iz = 1.0 / z
    xz, yz = x * iz, y * iz
    zero = np.zeros_like(x)
    ju = fx * np.stack([iz, zero, -xz * iz, -xz * yz, 1.0 + xz * xz, -yz], -1)
    jv = fy * np.stack([zero, iz, -yz * iz, -(1.0 + yz * yz), xz * yz, xz], -1)
    return np.stack([ju, jv], 1)


def reprojection_errors(T_cw: np.ndarray, X: np.ndarray, z: np.ndarray, K: np.ndarray):
    """Camera-frame points (N, 3) and pixel errors ``proj - z`` (N, 2)."""
    Pc = X @ T_cw[:3, :3].T + T_cw[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = Pc[:, :2] / Pc[:, 2:3] * np.diag(K)[:2] + K[:2, 2]
    return Pc, uv - z


def _jacobian_rows(xz: np.ndarray, yz: np.ndarray, iz: np.ndarray, fx: float, fy: float):
    """Rows of :func:`projection_jacobian` as two (N, 6) arrays, built column by column."""
    Ju = np.empty((len(xz), 6))
    Jv = np.empty((len(xz), 6))
    Ju[:, 0], Ju[:, 1], Ju[:, 2] = fx * iz, 0.0, -fx * xz * iz
    Ju[:, 3], Ju[:, 4], Ju[:, 5] = -fx * xz * yz, fx * (1.0 + xz * xz), -fx * yz
    Jv[:, 0], Jv[:, 1], Jv[:, 2] = 0.0, fy * iz, -fy * yz * iz
    Jv[:, 3], Jv[:, 4], Jv[:, 5] = -fy * (1.0 + yz * yz), fy * xz * yz, fy * xz
    return Ju, Jv


def refine_pose(
    T_cw: np.ndarray,
    X: np.ndarray,
    z: np.ndarray,
    sigma_px: np.ndarray,
    K: np.ndarray,
    tukey_c: float = 4.685,
    min_sigma: float = 0.7,
    max_error_px: float = 3.0,
    iterations: int = 10,
    tol: float = 1e-6,
    rotation_only: bool = False,
) -> PoseFit:
    """Eq. 3.23 by IRLS with Tukey weights. ``X`` world points (N, 3), ``z`` measured pixels
    (N, 2), ``sigma_px`` their noise (N,). Inliers: within the Tukey cut and within
    ``max_error_px * sigma_px``. Written for few NumPy calls per iteration (it runs twice per
    frame): the update ``T <- exp(xi) T`` is ``R <- dR R, t <- dR t + rho``.
    ``rotation_only`` keeps the camera centre (for a handful of points, e.g. a sparse coarse
    stage, where translation and rotation cannot be told apart)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    R, t = T_cw[:3, :3].copy(), T_cw[:3, 3].copy()
    inv_s = 1.0 / sigma_px
    it = 0
    for it in range(1, iterations + 1):  # noqa: B007
        Pc = X @ R.T + t
        front = Pc[:, 2] > 1e-9
        iz = 1.0 / np.where(front, Pc[:, 2], 1.0)
        xz, yz = Pc[:, 0] * iz, Pc[:, 1] * iz
        ex, ey = fx * xz + cx - z[:, 0], fy * yz + cy - z[:, 1]
        r = np.sqrt(ex * ex + ey * ey) * inv_s
        s = robust_scale(r[front], min_sigma)
        w = tukey_weights(r, tukey_c * s) * front * inv_s * inv_s
        if np.count_nonzero(w) < 6:
            break
        Ju, Jv = _jacobian_rows(xz, yz, iz, fx, fy)
        Juw, Jvw = Ju * w[:, None], Jv * w[:, None]
        H = Juw.T @ Ju + Jvw.T @ Jv
        g = Juw.T @ ex + Jvw.T @ ey
        dof = slice(3, 6) if rotation_only else slice(0, 6)
        xi = np.zeros(6)
        try:
            Hs = H[dof, dof]
            xi[dof] = -np.linalg.solve(Hs + np.eye(len(Hs)) * (1e-9 * np.trace(Hs)), g[dof])
        except np.linalg.LinAlgError:
            break
        dR = cv2.Rodrigues(xi[3:])[0]
        C = -R.T @ t  # rotation-only: about the camera centre
        R = dR @ R
        t = -R @ C if rotation_only else dR @ t + xi[:3]
        if float(xi @ xi) < tol * tol:
            break
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    Pc, e = reprojection_errors(T, X, z, K)
    front = Pc[:, 2] > 1e-9
    err = np.where(front, np.linalg.norm(np.nan_to_num(e), axis=1), np.inf)
    r = err / sigma_px
    s = robust_scale(r[front], min_sigma)
    inl = front & (r < tukey_c * s) & (r < max_error_px)
    return PoseFit(T, inl, err, s, it)
