"""The visited grid (thesis §5.2.3) and the positions not to explore again (§5.3.2)."""

from __future__ import annotations

import math

import numpy as np

from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.rescale import rescale_layer, rescale_points
from monoexplore.messages import GridCells, Header


def visited_square(geo: GridGeometry, x: float, y: float, side_m: float) -> np.ndarray:
    """§5.2.3: bool (H, W) of the cells whose centre lies in the ``side_m`` square (axis
    aligned, the drone's size: 70 cm) centred on (x, y)."""
    xs, ys = geo.centres()
    half = side_m / 2.0
    return (np.abs(xs - x) <= half) & (np.abs(ys - y) <= half)


def square_slices(geo: GridGeometry, x: float, y: float, side_m: float) -> tuple[slice, slice]:
    """Row and column slices of :func:`visited_square` (the fast path: no full-grid test)."""
    r, half = geo.resolution_m, side_m / 2.0
    c0 = int(np.ceil((x - half - geo.origin_xy[0]) / r - 0.5 - 1e-9))
    c1 = int(np.floor((x + half - geo.origin_xy[0]) / r - 0.5 + 1e-9))
    r0 = int(np.ceil((y - half - geo.origin_xy[1]) / r - 0.5 - 1e-9))
    r1 = int(np.floor((y + half - geo.origin_xy[1]) / r - 0.5 + 1e-9))
    return slice(max(r0, 0), max(r1 + 1, 0)), slice(max(c0, 0), max(c1 + 1, 0))


def disc_mask(geo: GridGeometry, centres_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """Cells whose centre is within ``radius_m`` of any of the (N, 2) centres (each disc
    evaluated in its own bounding window of cells, not over the whole grid)."""
    out = np.zeros(geo.shape, dtype=bool)
    r, n = geo.resolution_m, math.ceil(radius_m / geo.resolution_m) + 1
    for cx, cy in np.asarray(centres_xy, dtype=float).reshape(-1, 2):
        r0, c0 = geo.cell_of(cx, cy)
        rows = np.arange(max(r0 - n, 0), min(r0 + n + 1, geo.height))
        cols = np.arange(max(c0 - n, 0), min(c0 + n + 1, geo.width))
        if len(rows) == 0 or len(cols) == 0:
            continue
        ys = geo.origin_xy[1] + (rows + 0.5) * r
        xs = geo.origin_xy[0] + (cols + 0.5) * r
        win = (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2 <= radius_m**2
        out[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] |= win
    return out


class VisitedMap:
    """Visited cells plus the not-explorable positions saved after tracking losses."""

    def __init__(self, geometry: GridGeometry, side_m: float, no_explore_radius_m: float) -> None:
        self.geometry = geometry
        self.side_m = side_m
        self.no_explore_radius_m = no_explore_radius_m
        self.visited = np.zeros(geometry.shape, dtype=bool)
        self.no_explore_xy = np.zeros((0, 2))
        self.no_explore = np.zeros(geometry.shape, dtype=bool)

    def mark(self, pose: DronePose) -> bool:
        """Mark the 70 cm square around ``pose``; True if any cell was new."""
        rs, cs = square_slices(self.geometry, pose.x, pose.y, self.side_m)
        block = self.visited[rs, cs]
        changed = bool((~block).any())
        block[...] = True
        return changed

    def add_no_explore(self, x: float, y: float) -> None:
        """§5.3.2: a tracking-loss position, never to be chosen as a target again."""
        self.no_explore_xy = np.vstack([self.no_explore_xy, [x, y]])
        self.no_explore |= disc_mask(self.geometry, np.array([[x, y]]), self.no_explore_radius_m)

    def rescale(self, fixed: tuple[float, float, float], factor: float) -> None:
        self.visited = rescale_layer(self.visited, self.geometry, fixed[:2], factor)
        self.no_explore_xy = rescale_points(self.no_explore_xy, fixed[:2], factor)
        self.no_explore = disc_mask(self.geometry, self.no_explore_xy, self.no_explore_radius_m)

    def to_msg(self, header: Header) -> GridCells:
        """The visited cells as ``nav_msgs/GridCells`` (cell centres, map frame)."""
        rows, cols = np.nonzero(self.visited)
        cells = np.stack(self.geometry.centre_of(rows, cols), axis=-1).reshape(-1, 2)
        cells.setflags(write=False)
        r = self.geometry.resolution_m
        return GridCells(header, r, r, cells)
