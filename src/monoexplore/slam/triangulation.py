"""New map points from a keyframe pair (thesis §3.1.1, "triangulation with the nearest
keyframe"): each new corner's ray is projected into the other keyframe as an epipolar segment
over the plausible depth range, the corners near that segment are compared by ZNCC of their
patches, the best unique match is refined to sub-pixel and triangulated."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from monoexplore.geometry.transforms import invert_T as invert
from monoexplore.slam.features import Corners
from monoexplore.slam.patch_search import (
    align,
    sample,
    templates_from_samples,
    warped_template_coords,
)
from monoexplore.slam.pyramid import Mosaic, PinholeCamera
from monoexplore.slam.se3 import camera_centre
from monoexplore.slam.two_view import triangulate, triangulation_angles


def epipolar_segments(T_ba: np.ndarray, xa: np.ndarray, d_near: float, d_far: float,
                      cam: PinholeCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel end points (N, 2) x 2 in B of each A-ray between the depths, and a valid mask."""
    rays = np.column_stack([xa, np.ones(len(xa))]) @ T_ba[:3, :3].T
    t = T_ba[:3, 3]
    # keep the near end in front of B
    with np.errstate(divide="ignore", invalid="ignore"):
        d_min_front = np.where(rays[:, 2] > 0, (1e-3 - t[2]) / rays[:, 2], np.inf)
    near = np.maximum(d_near, np.where(rays[:, 2] > 0, d_min_front, d_near))
    far_z = d_far * rays[:, 2] + t[2]
    ok = (far_z > 1e-3) & (near < d_far)
    p_near = near[:, None] * rays + t
    p_far = d_far * rays + t
    safe = lambda p: np.where(p[:, 2:3] > 1e-3, p, np.array([0.0, 0.0, 1.0]))  # noqa: E731
    return cam.project(safe(p_near)), cam.project(safe(p_far)), ok


def segment_distances(e0: np.ndarray, e1: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distances (N, M) from points q (M, 2) to the segments e0-e1 (N, 2 each): the dense
    reference for :func:`segment_candidates`."""
    d = e1 - e0
    L2 = np.maximum((d * d).sum(1), 1e-12)
    w = q[None, :, :] - e0[:, None, :]
    s = np.clip((w * d[:, None, :]).sum(2) / L2[:, None], 0.0, 1.0)
    closest = e0[:, None, :] + s[..., None] * d[:, None, :]
    return np.linalg.norm(q[None, :, :] - closest, axis=2)


def best_unique(scores: np.ndarray, targets: np.ndarray, min_score: float,
                exclusion_px: float, margin: float = 0.03) -> np.ndarray:
    """Per row the column of the best score, or -1 if below ``min_score`` or ambiguous: a
    runner-up within ``margin`` that lies farther than ``exclusion_px`` from the winner (a
    neighbouring corner of the same blob is no ambiguity). The dense reference for
    :func:`best_unique_sparse`."""
    if scores.shape[1] == 0:
        return np.full(len(scores), -1)
    rows = np.arange(len(scores))
    best = np.argmax(scores, axis=1)
    top = scores[rows, best]
    near = np.linalg.norm(targets[None, :, :] - targets[best][:, None, :], axis=2) <= exclusion_px
    rival = np.where(near, -np.inf, scores).max(axis=1)
    ok = (top >= min_score) & (rival < top - margin)
    return np.where(ok, best, -1)


def segment_candidates(e0: np.ndarray, e1: np.ndarray, q: np.ndarray,
                       max_dist: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs (row i, column j, distance) with point ``q_j`` within ``max_dist`` of segment
    ``e0_i-e1_i``: what :func:`segment_distances` gives, without its dense (N, M, 2) arrays.
    The distance to the segment's line (one (N, 3) x (3, M) product) is a lower bound of the
    distance to the segment, so only the pairs near the line are measured exactly."""
    d = e1 - e0
    L = np.linalg.norm(d, axis=1)
    short = L < 1e-6  # a point-like segment: its line is undefined, test all of its pairs
    n = np.column_stack([-d[:, 1], d[:, 0]]) / np.where(short, 1.0, L)[:, None]
    line = np.column_stack([n, -(n * e0).sum(1)])
    near_line = np.abs(line @ np.column_stack([q, np.ones(len(q))]).T) <= max_dist + 1e-9
    near_line[short] = True
    rows, cols = np.nonzero(near_line)
    de = d[rows]
    s_ = np.clip(((q[cols] - e0[rows]) * de).sum(1) / np.maximum((de * de).sum(1), 1e-12),
                 0.0, 1.0)
    dist = np.linalg.norm(q[cols] - (e0[rows] + s_[:, None] * de), axis=1)
    keep = dist <= max_dist
    return rows[keep], cols[keep], dist[keep]


def best_unique_sparse(rows: np.ndarray, cols: np.ndarray, scores: np.ndarray, n_rows: int,
                       targets: np.ndarray, min_score: float, exclusion_px: float,
                       margin: float = 0.03) -> np.ndarray:
    """:func:`best_unique` over the listed (row, column, score) entries only (every other
    score -inf): per row the column of the best score, or -1."""
    out = np.full(n_rows, -1)
    if len(rows) == 0:
        return out
    order = np.lexsort((cols, -scores, rows))  # per row: best first, ties to the lower column
    r, c, v = rows[order], cols[order], scores[order]
    first = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
    best_c = np.full(n_rows, -1)
    top = np.full(n_rows, -np.inf)
    best_c[r[first]], top[r[first]] = c[first], v[first]
    far = np.linalg.norm(targets[c] - targets[best_c[r]], axis=1) > exclusion_px
    rival = np.full(n_rows, -np.inf)
    np.maximum.at(rival, r[far], v[far])
    ok = (top >= min_score) & (rival < top - margin)
    return np.where(ok, best_c, -1)


def refine_subpixel(mosaic_a: Mosaic, mosaic_b: Mosaic, px_a: np.ndarray, px_b: np.ndarray,
                    level: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Translation-only patch alignment of A's corners in B, at their own level."""
    ext = sample(mosaic_a.image, warped_template_coords(mosaic_a.to_mosaic(px_a, level),
                                                        np.tile(np.eye(2), (len(px_a), 1, 1)),
                                                        size))
    tpl = templates_from_samples(ext, size)
    lo, hi = mosaic_b.bounds(level)
    pos, score, ok = align(mosaic_b.image, tpl, mosaic_b.to_mosaic(px_b, level), lo, hi,
                           max_shift=2.0)
    return mosaic_b.from_mosaic(pos, level), ok & (score > 0.8)


def match_along_epipolar(
    T_a: np.ndarray, T_b: np.ndarray, ca: Corners, desc_a: np.ndarray, cb: Corners,
    desc_b: np.ndarray, depth_range: tuple[float, float], cam: PinholeCamera,
    max_dist_px: float, min_ncc: float, pause: Callable[[], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Best unique epipolar match in B for each corner of A: (idx_a, idx_b). ``pause()`` is
    called before each pyramid level (the mapping thread gives way to the tracker there)."""
    T_ba = T_b @ invert(T_a)
    e0, e1, ok = epipolar_segments(T_ba, cam.normalise(ca.px), *depth_range, cam)
    ia_all, ib_all = [], []
    for lv in np.unique(ca.level):
        if pause is not None:
            pause()
        ia = np.flatnonzero((ca.level == lv) & ok)
        ib = np.flatnonzero(cb.level == lv)
        if len(ia) == 0 or len(ib) == 0:
            continue
        r, c, _ = segment_candidates(e0[ia], e1[ia], cb.px[ib], max_dist_px * (1 << int(lv)))
        scores = np.einsum("ij,ij->i", desc_a[ia][r], desc_b[ib][c])
        best = best_unique_sparse(r, c, scores, len(ia), cb.px[ib], min_ncc,
                                  3.0 * (1 << int(lv)))
        m = best >= 0
        ia_all.append(ia[m])
        ib_all.append(ib[best[m]])
    if not ia_all:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(ia_all), np.concatenate(ib_all)


def checked_triangulation(T_a: np.ndarray, T_b: np.ndarray, px_a: np.ndarray, px_b: np.ndarray,
                          level: np.ndarray, cam: PinholeCamera, min_angle_rad: float,
                          max_err_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate, keep points in front of both, re-projecting within ``max_err_px * 2^level``
    and seen under at least ``min_angle_rad``. Returns (xyz, ok)."""
    X = triangulate(T_a, T_b, cam.normalise(px_a), cam.normalise(px_b))
    ok = np.isfinite(X).all(1)
    X = np.where(ok[:, None], X, 0.0)
    tol = max_err_px * 2.0 ** level
    for T, px in ((T_a, px_a), (T_b, px_b)):
        Pc = X @ T[:3, :3].T + T[:3, 3]
        ok &= Pc[:, 2] > 1e-6
        proj = cam.project(np.where(Pc[:, 2:3] > 1e-6, Pc, 1.0))
        ok &= np.linalg.norm(proj - px, axis=1) < tol
    ang = triangulation_angles(camera_centre(T_a), camera_centre(T_b), X)
    return X, ok & (ang >= min_angle_rad)
