"""FAST corners on every pyramid level, filtered by the Shi-Tomasi score (thesis §3.1.1,
eqs. 3.4-3.8), spread over the image with a grid, plus the 8x8 patch descriptors the mapper's
epipolar search compares."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# cv2.cornerMinEigenVal on uint8 with a 3x3 Sobel scales the tensor by (4 * block * 255)^-2 and
# sums over the block; this factor turns its output into the min eigenvalue of the *mean*
# structure tensor (eq. 3.7) in (grey level / pixel)^2.
_MIN_EIG_TO_GREY2 = 255.0**2 / 4.0


@dataclass(frozen=True)
class Corners:
    """Corners in level-0 pixel coordinates, with their detection level and score."""

    px: np.ndarray  # (N, 2)
    level: np.ndarray  # (N,) int
    score: np.ndarray  # (N,) Shi-Tomasi, (grey/px)^2

    def __len__(self) -> int:
        return len(self.level)

    @staticmethod
    def empty() -> Corners:
        return Corners(np.zeros((0, 2)), np.zeros(0, int), np.zeros(0))


def fast_corners(img: np.ndarray, threshold: int, margin: int) -> np.ndarray:
    """FAST-9 segment test with non-maximum suppression; (N, 2) pixel coordinates."""
    det = cv2.FastFeatureDetector_create(threshold, True, cv2.FAST_FEATURE_DETECTOR_TYPE_9_16)
    kps = det.detect(img)
    if not kps:
        return np.zeros((0, 2))
    pts = np.array([k.pt for k in kps])
    h, w = img.shape
    keep = (
        (pts[:, 0] >= margin)
        & (pts[:, 1] >= margin)
        & (pts[:, 0] < w - margin)
        & (pts[:, 1] < h - margin)
    )
    return pts[keep]


def shi_tomasi_scores(img: np.ndarray, pts: np.ndarray, block: int = 5) -> np.ndarray:
    """Eq. 3.8: min eigenvalue of the structure tensor around each (integer) point."""
    eig = cv2.cornerMinEigenVal(img, block, 3)
    ij = np.round(pts).astype(int)
    return eig[ij[:, 1], ij[:, 0]] * _MIN_EIG_TO_GREY2


def grid_best(pts: np.ndarray, scores: np.ndarray, cell: int, limit: int) -> np.ndarray:
    """Indices of the best-scoring point per ``cell`` x ``cell`` bucket, at most ``limit``."""
    if len(pts) == 0:
        return np.zeros(0, int)
    cx = (pts[:, 0] // cell).astype(np.int64)
    cy = (pts[:, 1] // cell).astype(np.int64)
    key = cy * 100_000 + cx
    order = np.lexsort((-scores, key))
    _, first = np.unique(key[order], return_index=True)
    best = order[first]
    best = best[np.argsort(-scores[best])]
    return best[:limit]


def detect_corners(
    levels: tuple[np.ndarray, ...],
    fast_threshold: int,
    min_score: float,
    cell_px: int | None,
    limit_per_level: int,
    margin_px: int,
) -> Corners:
    """FAST on each level, Shi-Tomasi filter, grid spread (``cell_px=None``: no spreading,
    every corner); coordinates scaled to level 0."""
    out_px, out_lv, out_sc = [], [], []
    for lv, img in enumerate(levels):
        pts = fast_corners(img, fast_threshold, margin_px)
        if len(pts) == 0:
            continue
        sc = shi_tomasi_scores(img, pts)
        good = sc >= min_score
        pts, sc = pts[good], sc[good]
        if cell_px is None:
            keep = np.argsort(-sc)[:limit_per_level]
        else:
            keep = grid_best(pts, sc, max(4, cell_px >> lv), limit_per_level)
        out_px.append(pts[keep] * (1 << lv))
        out_lv.append(np.full(len(keep), lv))
        out_sc.append(sc[keep])
    if not out_px:
        return Corners.empty()
    return Corners(np.concatenate(out_px), np.concatenate(out_lv), np.concatenate(out_sc))


def patch_descriptors(
    levels: tuple[np.ndarray, ...], corners: Corners, size: int
) -> np.ndarray:
    """Zero-mean, unit-norm ``size`` x ``size`` patches at each corner's own level, (N, size^2).

    The dot product of two descriptors is their normalised cross-correlation (ZNCC), i.e.
    ``1 - ZMSSD / 2`` of the normalised patches."""
    out = np.zeros((len(corners), size * size), np.float32)
    half = (size - 1) / 2.0
    grid = np.stack(np.meshgrid(np.arange(size) - half, np.arange(size) - half), -1).reshape(-1, 2)
    for lv in np.unique(corners.level):
        idx = np.flatnonzero(corners.level == lv)
        c = corners.px[idx] / (1 << int(lv))
        coords = (c[:, None, :] + grid[None]).astype(np.float32)
        patches = cv2.remap(
            levels[int(lv)], coords[..., 0], coords[..., 1], cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).astype(np.float32)
        out[idx] = patches
    out -= out.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.maximum(norm, 1e-6)
