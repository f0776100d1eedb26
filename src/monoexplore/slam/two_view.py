"""Two-view geometry (thesis eqs. 3.9-3.20): five-point essential matrix with RANSAC, the one
physical decomposition of the four, and linear triangulation.

Convention: ``x1``, ``x2`` are normalised image coordinates (N, 2) in views 1 and 2 and the
relative pose maps view-1 coordinates to view 2: ``X2 = R X1 + t`` (``T_21``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RelativePose:
    R: np.ndarray  # (3, 3)
    t: np.ndarray  # (3,) unit length
    points: np.ndarray  # (N, 3) triangulated in view 1 (NaN where rejected)
    inliers: np.ndarray  # (N,) bool: RANSAC inlier, in front of both views


def essential_matrix(
    x1: np.ndarray, x2: np.ndarray, threshold: float, prob: float = 0.999, seed: int = 0
) -> tuple[np.ndarray | None, np.ndarray]:
    """Eq. 3.11 by Nister's five-point solver inside RANSAC (OpenCV's USAC, which adds local
    optimisation of the best model: ~5x smaller rotation error than plain RANSAC on the tests'
    scenes); ``threshold`` in normalised units. Returns (E or None, inlier mask)."""
    if len(x1) < 5:
        return None, np.zeros(len(x1), bool)
    cv2.setRNGSeed(seed)
    E, mask = cv2.findEssentialMat(
        x1.astype(np.float64), x2.astype(np.float64), np.eye(3), cv2.USAC_DEFAULT, prob, threshold
    )
    if E is None or E.shape[0] < 3 or mask is None:  # degenerate configuration
        return None, np.zeros(len(x1), bool)
    return E[:3], mask.ravel().astype(bool)  # several stacked solutions: take the first


def triangulate(T1: np.ndarray, T2: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation of normalised correspondences; T1, T2 are 4x4 world->camera.
    Returns world points (N, 3)."""
    if len(x1) == 0:
        return np.zeros((0, 3))
    Xh = cv2.triangulatePoints(T1[:3], T2[:3], x1.T.astype(np.float64), x2.T.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (Xh[:3] / Xh[3]).T


def depths(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    return X @ T[2, :3] + T[2, 3]


def decomposition_candidates(E: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four (R, t) of eqs. 3.17-3.19: two rotations times the two signs of t."""
    R1, R2, t = cv2.decomposeEssentialMat(E)
    t = t.ravel()
    return [(R1, t), (R1, -t), (R2, t), (R2, -t)]


def select_decomposition(
    E: np.ndarray, x1: np.ndarray, x2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The only physical solution: most points in front of both cameras (cheirality).

    Returns R, t, the points in view 1 and the mask of points in front of both views."""
    best = None
    T1 = np.eye(4)
    for R, t in decomposition_candidates(E):
        T2 = np.eye(4)
        T2[:3, :3], T2[:3, 3] = R, t
        X = triangulate(T1, T2, x1, x2)
        front = np.isfinite(X).all(1) & (depths(T1, X) > 0) & (depths(T2, X) > 0)
        n = int(front.sum())
        if best is None or n > best[0]:
            best = (n, R, t, X, front)
    assert best is not None
    return best[1], best[2], best[3], best[4]


def parallax_angles(R: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Angle (rad) between each view-1 ray and the rotation-compensated view-2 ray: zero for a
    pure rotation, so it measures the baseline the initialisation has."""
    r1 = np.column_stack([x1, np.ones(len(x1))])
    r2 = np.column_stack([x2, np.ones(len(x2))]) @ R  # R^T r2, row-wise
    r1 /= np.linalg.norm(r1, axis=1, keepdims=True)
    r2 /= np.linalg.norm(r2, axis=1, keepdims=True)
    return np.arccos(np.clip((r1 * r2).sum(1), -1.0, 1.0))


def triangulation_angles(C1: np.ndarray, C2: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Angle (rad) at each point between the rays to camera centres C1 and C2."""
    a = C1[None] - X
    b = C2[None] - X
    cos = (a * b).sum(1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def relative_pose(
    x1: np.ndarray, x2: np.ndarray, threshold: float, min_angle_rad: float = 0.0
) -> RelativePose | None:
    """Essential matrix + decomposition + triangulation; inliers need the minimum
    triangulation angle. None if no essential matrix is found."""
    E, mask = essential_matrix(x1, x2, threshold)
    if E is None:
        return None
    R, t, X, front = select_decomposition(E, x1[mask], x2[mask])
    pts = np.full((len(x1), 3), np.nan)
    inl = np.zeros(len(x1), bool)
    idx = np.flatnonzero(mask)
    C2 = -R.T @ t
    ang = triangulation_angles(np.zeros(3), C2, np.where(front[:, None], X, 0.0))
    good = front & (ang >= min_angle_rad)
    pts[idx[good]] = X[good]
    inl[idx[good]] = True
    return RelativePose(R, t / np.linalg.norm(t), pts, inl)
