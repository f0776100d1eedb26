"""Nearest-frontier baseline (Yamauchi 1997; thesis §3.3.2 'frontier based', Fig. 3.14).

Frontier cells are known free cells next to unknown ones; 8-connected frontier cells form a
region; regions smaller than about the drone's width plus 10-15 cm are dropped. The drone
goes to the region with the shortest obstacle-free path (Dijkstra on the 8-connected grid of
cells with enough clearance, SciPy ``csgraph``), to that region's nearest reachable cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from monoexplore.explore.config import FrontierConfig
from monoexplore.explore.raycast import bresenham_line
from monoexplore.explore.targets import PlanningMaps

_EIGHT = np.ones((3, 3), dtype=bool)
_STEPS = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0)))


@dataclass(frozen=True, slots=True)
class FrontierPlan:
    row: int
    col: int
    path_cells: np.ndarray  # (n, 2) (row, col) from the drone's cell to the target
    path_length_m: float
    look_deg: int  # towards the unknown side of the frontier
    regions: int  # frontier regions that passed the size filter
    far: bool = False  # a look at the frontier from afar (``far_view_m``)
    front_cell: tuple[int, int] = (-1, -1)  # the frontier cell looked at (far looks)


def frontier_cells(known_free: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """Known free cells 8-adjacent to at least one unknown cell."""
    return known_free & ndimage.binary_dilation(unknown, structure=_EIGHT)


def frontier_regions(frontier: np.ndarray, min_cells: int) -> tuple[np.ndarray, int]:
    """Label 8-connected frontier regions; regions under ``min_cells`` cells get label 0."""
    labels, n = ndimage.label(frontier, structure=_EIGHT)
    if n == 0:
        return labels, 0
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = sizes >= min_cells
    keep[0] = False
    remap = np.zeros(n + 1, dtype=np.int64)
    remap[keep] = np.arange(1, int(keep.sum()) + 1)
    return remap[labels], int(keep.sum())


def grid_graph(traversable: np.ndarray) -> sparse.csr_matrix:
    """Undirected 8-connected graph over traversable cells; edge weight = step length (cells)."""
    h, w = traversable.shape
    idx = np.arange(h * w).reshape(h, w)
    src, dst, wts = [], [], []
    for dr, dc, length in _STEPS:
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = traversable[r0:r1, c0:c1] & traversable[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        src.append(idx[r0:r1, c0:c1][a])
        dst.append(idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a])
        wts.append(np.full(int(a.sum()), length))
    s, d, wt = np.concatenate(src), np.concatenate(dst), np.concatenate(wts)
    return sparse.csr_matrix((wt, (s, d)), shape=(h * w, h * w))


def path_to(predecessors: np.ndarray, target: int, width: int) -> np.ndarray:
    """Walk Dijkstra's predecessors back from ``target``; (n, 2) (row, col), start first."""
    out = [target]
    while predecessors[out[-1]] >= 0:
        out.append(int(predecessors[out[-1]]))
    flat = np.array(out[::-1])
    return np.stack([flat // width, flat % width], axis=1)


def look_towards_unknown(unknown: np.ndarray, row: int, col: int) -> int:
    """Heading (deg) from a frontier cell towards the mean of its unknown 8-neighbours."""
    h, w = unknown.shape
    dr, dc = np.mgrid[-1:2, -1:2]
    rr, cc = row + dr, col + dc
    ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    sel = np.zeros_like(ok)
    sel[ok] = unknown[rr[ok], cc[ok]]
    if not sel.any():
        return 0
    return round(math.degrees(math.atan2(dr[sel].mean(), dc[sel].mean()))) % 360


def nearest_frontier(
    maps: PlanningMaps, unknown: np.ndarray, start: tuple[int, int], cfg: FrontierConfig,
    unknown_clearance_m: float = 0.0, path_unknown_clearance_m: float = 0.0,
    far_excluded: np.ndarray | None = None, path_clearance_m: float | None = None,
    goal_clearance_m: float | None = None,
) -> FrontierPlan | None:
    """The nearest (by path length) reachable cell of a large-enough frontier region.

    ``unknown`` is the unknown space worth looking at (frontier cells border it); the
    clearances from unknown space are measured against ``maps.dist_unk_m`` (all unknown
    space: it may hide a featureless surface). With ``unknown_clearance_m`` > 0 the goal is
    not the frontier cell itself but the nearest safe cell within ``unknown_clearance_m`` +
    0.3 m of one, that far from the unknown (issue 11).

    With ``far_excluded`` (a mask of frontier cells not to look at from afar again) and
    ``cfg.far_view_m``, a goal may also be a safe cell ``far_view_m`` away from a frontier
    cell that it sees across proven cells (no obstacle, no unknown on the line): from there
    the level camera sees the floor at the frontier, which it cannot from next to it."""
    geo = maps.geometry
    free = (maps.known_free | maps.visited) & ~maps.obstacle
    safe = free & (maps.dist_obj_m >= (cfg.clearance_m if goal_clearance_m is None
                                       else goal_clearance_m))
    # the path keeps the clearances, or (a drone left too close by a map change) at least the
    # ones it has now, so it can always back away (the FFC rays' rule)
    path_m = cfg.clearance_m if path_clearance_m is None else path_clearance_m
    trav = free & (maps.dist_obj_m >= min(path_m, maps.dist_obj_m[start]))
    if path_unknown_clearance_m > 0:
        trav &= maps.dist_unk_m >= min(path_unknown_clearance_m, maps.dist_unk_m[start])
    trav[start] = True
    min_cells = math.ceil(cfg.min_frontier_size_m / geo.resolution_m - 1e-9)
    front = frontier_cells(maps.known_free, unknown) & ~maps.visited & ~maps.no_explore
    labels, n_regions = frontier_regions(front, min_cells)
    near = _goal_cells(labels > 0, safe & trav, maps.dist_unk_m, unknown_clearance_m,
                       geo.resolution_m)
    far, front_of = None, None
    if far_excluded is not None and cfg.far_view_m:
        lo, hi = cfg.far_view_m
        far_front = (labels > 0) & ~far_excluded
        if far_front.any():
            d, front_of = ndimage.distance_transform_edt(~far_front, return_indices=True)
            d = d * geo.resolution_m
            far = (safe & trav & (d >= lo - 1e-9) & (d <= hi + 1e-9)
                   & (maps.dist_unk_m >= unknown_clearance_m) & ~near)
    goal = near if far is None else near | far
    if not goal.any():
        return None
    s = start[0] * geo.width + start[1]
    dist, pred = csgraph.dijkstra(grid_graph(trav), directed=False, indices=s,
                                  return_predecessors=True)
    dist = np.where(goal.ravel(), dist, np.inf)

    def near_plan(t: int) -> FrontierPlan:
        row, col = divmod(t, geo.width)
        return FrontierPlan(row, col, path_to(pred, t, geo.width),
                            float(dist[t]) * geo.resolution_m,
                            look_at_frontier(labels > 0, unknown, row, col), n_regions)

    if far is None:
        t = int(np.argmin(dist))
        return near_plan(t) if np.isfinite(dist[t]) else None
    see = (maps.known_free | maps.visited) & ~maps.obstacle
    order = np.argsort(dist, kind="stable")
    for t in order[:_MAX_CANDIDATES]:
        t = int(t)
        if not np.isfinite(dist[t]):
            return None
        row, col = divmod(t, geo.width)
        if near[row, col]:
            return near_plan(t)
        assert front_of is not None
        fr, fc = int(front_of[0][row, col]), int(front_of[1][row, col])
        if line_of_sight(see, (row, col), (fr, fc)):
            look = round(math.degrees(math.atan2(fr - row, fc - col))) % 360
            return FrontierPlan(row, col, path_to(pred, t, geo.width),
                                float(dist[t]) * geo.resolution_m, look, n_regions,
                                far=True, front_cell=(fr, fc))
    return None


_MAX_CANDIDATES = 400  # far-look candidates tried for a line of sight, nearest first


def view_cone(shape: tuple[int, int], row: int, col: int, heading_deg: float,
              half_angle_deg: float, range_cells: float) -> np.ndarray:
    """Cells within ``range_cells`` of cell (row, col) and within ``half_angle_deg`` of the
    grid heading ``heading_deg`` (degrees of atan2(d_row, d_col), as ``look_deg``): what a
    look from there covers, occlusion ignored. The cell itself is in it."""
    h, w = shape
    n = math.ceil(range_cells)
    r0, r1 = max(row - n, 0), min(row + n + 1, h)
    c0, c1 = max(col - n, 0), min(col + n + 1, w)
    out = np.zeros(shape, dtype=bool)
    if r0 >= r1 or c0 >= c1:
        return out
    dr = np.arange(r0, r1)[:, None] - row
    dc = np.arange(c0, c1)[None, :] - col
    ang = np.degrees(np.arctan2(dr, dc))
    off = np.abs((ang - heading_deg + 180.0) % 360.0 - 180.0)
    out[r0:r1, c0:c1] = ((dr * dr + dc * dc <= range_cells * range_cells)
                         & ((off <= half_angle_deg + 1e-9) | ((dr == 0) & (dc == 0))))
    return out


def line_of_sight(see: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Every cell of the Bresenham line a -> b, ``b`` excluded (the frontier cell itself
    borders the unknown), is in ``see``."""
    cells = np.array(bresenham_line(a[1], a[0], b[1], b[0]), dtype=np.int64)[:-1]
    return bool(see[cells[:, 1], cells[:, 0]].all()) if len(cells) else True


def _goal_cells(front: np.ndarray, safe: np.ndarray, dist_unk_m: np.ndarray,
                unknown_clearance_m: float, resolution_m: float) -> np.ndarray:
    """Safe cells on a frontier, or (with a clearance) within clearance + 0.3 m of one and at
    least the clearance from unknown space."""
    if unknown_clearance_m <= 0:
        return front & safe
    reach = math.ceil((unknown_clearance_m + 0.3) / resolution_m)
    near = ndimage.binary_dilation(front, structure=_EIGHT, iterations=reach)
    return near & safe & (dist_unk_m >= unknown_clearance_m)


def look_at_frontier(front: np.ndarray, unknown: np.ndarray, row: int, col: int) -> int:
    """Heading (deg) from cell (row, col) to the nearest frontier cell's unknown side (the
    frontier cell itself: look towards its unknown neighbours)."""
    if front[row, col]:
        return look_towards_unknown(unknown, row, col)
    _, (ir, ic) = ndimage.distance_transform_edt(~front, return_indices=True)
    fr, fc = int(ir[row, col]), int(ic[row, col])
    return round(math.degrees(math.atan2(fr - row, fc - col))) % 360
