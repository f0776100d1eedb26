"""Configuration space of a room being generated: where the hull centre can go.

A grid of cell centres over the outline holds each centre's exact floor-plane clearance (the
distance to the nearest wall line or obstacle footprint; 0 outside the outline). The
configuration space at radius r is the set of cells with clearance >= r; it is *connected*
when ``scipy.ndimage.label`` (4-connectivity) finds exactly one component. A raster sees
what lies between its cell centres only up to the clearance's Lipschitz bound (1): another
grid may find a 1 cm island or pinch the 10 cm grid missed. What carries over to any grid
is the tolerant form the tests check: every point with clearance >= r + 0.1 m is joined to
the start by a path with clearance >= r - 0.1 m (see docs/world.md, "Generated rooms").
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from monoexplore.world import geometry as geo
from monoexplore.world.floorplan import cell_centers
from monoexplore.world.room import BoxObstacle, Obstacle


class FreeSpace:
    """Clearance grid of an outline, with obstacles added one at a time if they keep the
    configuration space at ``radius_m`` connected."""

    def __init__(self, outline, grid_m: float, radius_m: float) -> None:
        pts = np.asarray(outline, dtype=float)
        self.origin = pts.min(axis=0) - grid_m
        w, h = np.ceil((pts.max(axis=0) + grid_m - self.origin) / grid_m).astype(int)
        self.grid_m, self.radius_m = grid_m, radius_m
        self.centres = cell_centers(self.origin, grid_m, (int(h), int(w)))
        flat = self.centres.reshape(-1, 2)
        a, b = geo.polygon_edges(pts)
        wall = geo.distance_to_segments(flat, a, b).min(axis=1)
        inside = geo.point_in_polygon(flat, pts)
        self.clearance = np.where(inside, wall, 0.0).reshape(int(h), int(w))

    def connected(self, clearance: np.ndarray | None = None) -> bool:
        """Is the configuration space one component?"""
        c = self.clearance if clearance is None else clearance
        return ndimage.label(c >= self.radius_m)[1] == 1

    def points_with_clearance(self, min_clearance_m: float) -> np.ndarray:
        """Cell centres (K, 2) whose clearance is at least ``min_clearance_m``."""
        return self.centres[self.clearance >= min_clearance_m]

    def try_add(self, obstacle: Obstacle) -> bool:
        """Add the obstacle's footprint if the space stays connected; report whether it did."""
        trial = self.clearance.copy()
        rows, cols = self._window(obstacle)
        window = trial[rows, cols]  # a view
        d = geo.footprint_distance(obstacle, self.centres[rows, cols].reshape(-1, 2))
        np.minimum(window, d.reshape(window.shape), out=window)
        if not self.connected(trial):
            return False
        self.clearance = trial
        return True

    def _window(self, obstacle: Obstacle) -> tuple[slice, slice]:
        """Cells whose clearance the obstacle can bring below the radius."""
        if isinstance(obstacle, BoxObstacle):
            corners = geo.footprint_polygon(obstacle)
            lo, hi = corners.min(axis=0), corners.max(axis=0)
        else:
            lo = np.asarray(obstacle.center) - obstacle.radius
            hi = np.asarray(obstacle.center) + obstacle.radius
        reach = self.radius_m + self.grid_m
        c0, r0 = np.floor((lo - reach - self.origin) / self.grid_m).astype(int)
        c1, r1 = np.ceil((hi + reach - self.origin) / self.grid_m).astype(int)
        h, w = self.clearance.shape
        return slice(max(r0, 0), min(r1, h)), slice(max(c0, 0), min(c1, w))

