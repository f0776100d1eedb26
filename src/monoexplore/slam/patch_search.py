"""Vectorised patch search: warped keyframe templates found in the current image (thesis §3.1.1,
"a search in the neighbourhood of the projection ... after applying an affine transformation").

All points are processed at once: every image sample goes through one ``cv2.remap`` call.
Alignment is inverse-compositional Lucas-Kanade on the translation (Baker & Matthews 2004),
with gain and bias normalised so lighting changes do not bias it; the score of a match is the
zero-mean normalised cross-correlation (ZNCC) of template and image patch.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np


def patch_grid(size: int) -> np.ndarray:
    """Offsets (size^2, 2) of a size x size patch centred on its point (x fastest)."""
    half = (size - 1) / 2.0
    g = np.arange(size, dtype=np.float64) - half
    return np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)


@functools.lru_cache(maxsize=16)
def _grid32(size: int) -> np.ndarray:
    """:func:`patch_grid` as float32, built once per size (read-only: every frame's templates
    and alignments share it)."""
    g = patch_grid(size).astype(np.float32)
    g.flags.writeable = False
    return g


def sample(img: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` at ``coords`` (..., P, 2) -> (..., P) float32."""
    shape = coords.shape[:-1]
    if coords.size == 0:
        return np.zeros(shape, np.float32)
    # one two-channel float map (CV_32FC2): the same samples as separate x and y maps
    # (tests/test_slam_components.py), without splitting the coordinates into two copies
    c = np.ascontiguousarray(coords.reshape(-1, shape[-1], 2), dtype=np.float32)
    out = cv2.remap(img, c, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.astype(np.float32, copy=False).reshape(shape)


@dataclass
class Templates:
    """Zero-mean templates (N, P) with their gradients and inverse Gauss-Newton Hessians."""

    T0: np.ndarray
    norm: np.ndarray  # (N,) |T0|
    Jx: np.ndarray
    Jy: np.ndarray
    H_inv: np.ndarray  # (N, 2, 2)
    valid: np.ndarray  # (N,) enough texture

    def __len__(self) -> int:
        return len(self.valid)

    def subset(self, idx: np.ndarray) -> Templates:
        return Templates(
            self.T0[idx], self.norm[idx], self.Jx[idx], self.Jy[idx], self.H_inv[idx],
            self.valid[idx],
        )


def warped_template_coords(centre: np.ndarray, A: np.ndarray, size: int) -> np.ndarray:
    """Source-image coordinates (N, (size+2)^2, 2) of a size+2 patch: ``centre + A @ offset``.

    ``A`` (N, 2, 2) maps an offset in *current* search-level pixels to source-level pixels (the
    affine warp of PTAM); the extra one-pixel rim gives central-difference gradients."""
    g = _grid32(size + 2)
    A32 = A.astype(np.float32)
    c = centre.astype(np.float32)[:, None, :]
    return c + g[None, :, 0:1] * A32[:, None, :, 0] + g[None, :, 1:2] * A32[:, None, :, 1]


def templates_from_samples(ext: np.ndarray, size: int, min_grad: float = 1.0) -> Templates:
    """Build :class:`Templates` from (N, (size+2)^2) samples of the warped source patch."""
    n = len(ext)
    e = ext.reshape(n, size + 2, size + 2).astype(np.float32)
    p = size * size
    T = e[:, 1:-1, 1:-1].reshape(n, p)
    Jx = 0.5 * (e[:, 1:-1, 2:] - e[:, 1:-1, :-2]).reshape(n, p)
    Jy = 0.5 * (e[:, 2:, 1:-1] - e[:, :-2, 1:-1]).reshape(n, p)
    T0 = T - T.mean(1, keepdims=True)
    Jx -= Jx.mean(1, keepdims=True)
    Jy -= Jy.mean(1, keepdims=True)
    hxx, hxy, hyy = (Jx * Jx).sum(1), (Jx * Jy).sum(1), (Jy * Jy).sum(1)
    det = hxx * hyy - hxy * hxy
    valid = (det > (min_grad**2 * p) ** 2) & (np.minimum(hxx, hyy) > min_grad**2 * p)
    safe = np.where(valid, det, 1.0)
    H_inv = np.empty((n, 2, 2), np.float32)
    H_inv[:, 0, 0], H_inv[:, 0, 1], H_inv[:, 1, 0], H_inv[:, 1, 1] = hyy, -hxy, -hxy, hxx
    H_inv /= safe[:, None, None]
    return Templates(T0, np.sqrt((T0 * T0).sum(1)), Jx, Jy, H_inv, valid)


def zncc(I: np.ndarray, T0: np.ndarray, t_norm: np.ndarray) -> np.ndarray:
    """Zero-mean normalised cross-correlation of image patches (..., P) with templates."""
    I0 = I - I.mean(-1, keepdims=True)
    return (I0 * T0).sum(-1) / np.maximum(np.linalg.norm(I0, axis=-1) * t_norm, 1e-9)


def inside(pos: np.ndarray, lo: np.ndarray, hi: np.ndarray, r: float) -> np.ndarray:
    """Patch centres (N, 2) at least ``r`` inside their box ``lo``-``hi`` (N, 2 each)."""
    return ((pos >= lo + r) & (pos <= hi - r)).all(1)


def align(
    img: np.ndarray,
    tpl: Templates,
    start: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    iterations: int = 8,
    max_shift: float = 6.0,
    tol: float = 0.03,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse-compositional translation alignment of every template, from ``start`` (N, 2).

    ``lo``/``hi`` (N, 2) bound each point's image area (its level in a pyramid mosaic).
    Returns the positions (N, 2), their ZNCC scores (N,) and an ok mask (converged, inside,
    moved less than ``max_shift``). Converged points drop out of the iteration, so the cost
    follows the hard cases only."""
    grid = _grid32(round(np.sqrt(tpl.T0.shape[1])))
    pos = start.astype(np.float32).copy()
    step = np.full(len(pos), np.inf, np.float32)
    active = np.flatnonzero(tpl.valid)
    # the active points' own arrays, compacted only when some of them drop out
    p, p0 = pos[active], start[active]
    T0, Jx, Jy, Hi, norm = (tpl.T0[active], tpl.Jx[active], tpl.Jy[active], tpl.H_inv[active],
                            tpl.norm[active])
    for _ in range(iterations):
        if len(active) == 0:
            break
        I = sample(img, p[:, None, :] + grid[None])
        I -= I.mean(1, keepdims=True)
        ratio = norm / np.maximum(np.sqrt((I * I).sum(1)), 1e-9)
        e = I * ratio[:, None] - T0  # gain-normalised error
        bx, by = (Jx * e).sum(1), (Jy * e).sum(1)
        dp = np.stack([Hi[:, 0, 0] * bx + Hi[:, 0, 1] * by, Hi[:, 1, 0] * bx + Hi[:, 1, 1] * by], 1)
        p = p - dp
        pos[active] = p
        s = np.sqrt((dp * dp).sum(1))
        step[active] = s
        keep = (s >= tol) & ~(np.abs(p - p0).max(1) > max_shift)
        if not keep.all():
            active, p, p0 = active[keep], p[keep], p0[keep]
            T0, Jx, Jy, Hi, norm = T0[keep], Jx[keep], Jy[keep], Hi[keep], norm[keep]
    score = zncc(sample(img, pos[:, None, :] + grid[None]), tpl.T0, tpl.norm)
    moved = np.linalg.norm(pos - start, axis=1)
    ok = tpl.valid & inside(pos, lo, hi, grid.max() + 1.0) & (moved <= max_shift) & (step < 0.5)
    return pos.astype(np.float64), score, ok & np.isfinite(score)


def grid_search(
    img: np.ndarray, tpl: Templates, start: np.ndarray, radius: int, lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Exhaustive ZNCC search over integer offsets within ``radius`` of each start (coarse
    stage), by ``cv2.matchTemplate``. Returns the best positions (N, 2) and scores (N,)."""
    size = round(np.sqrt(tpl.T0.shape[1]))
    half = (size - 1) / 2.0
    out = start.astype(np.float64).copy()
    score = np.full(len(start), -1.0)
    tmpl = tpl.T0.reshape(-1, size, size)
    corner = np.round(start - half).astype(int) - radius  # window top-left
    span = size + 2 * radius
    fits = (corner >= lo).all(1) & (corner + span <= hi + 1).all(1) & tpl.valid
    for i in np.flatnonzero(fits):
        x0, y0 = corner[i]
        res = cv2.matchTemplate(img[y0:y0 + span, x0:x0 + span], tmpl[i], cv2.TM_CCOEFF_NORMED)
        _, best, _, loc = cv2.minMaxLoc(res)
        out[i] = (x0 + loc[0] + half, y0 + loc[1] + half)
        score[i] = best
    return out, score
