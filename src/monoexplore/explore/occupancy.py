"""The occupancy grid (thesis §5.2.2): point density for obstacles, ray casting for free space.

Two layers: ``counts`` (filtered map points per cell, recomputed from the *whole* current
cloud on every update, so bundle-adjustment moves of points are followed exactly) and
``free`` (accumulated from the rays cast at every pose). A cell is an obstacle when its
density probability (eq. 5.3) exceeds the threshold (1/3); an obstacle always wins over free.
"""

from __future__ import annotations

import numpy as np

from monoexplore.explore.config import GridConfig, RaycastConfig
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.raycast import (
    fov_offsets_deg,
    free_cells_from_rays,
    ray_cells,
    ray_directions,
    table_for,
)
from monoexplore.explore.rescale import rescale_layer, rescale_points
from monoexplore.messages import Header, OccupancyGrid

UNKNOWN = -1


def point_counts(points_xy: np.ndarray, geo: GridGeometry) -> tuple[np.ndarray, int]:
    """Points per cell (H, W) and how many points fell outside the grid."""
    rc = geo.cells_of(points_xy)
    ok = geo.inside(rc[:, 0], rc[:, 1])
    flat = rc[ok, 0] * geo.width + rc[ok, 1]
    counts = np.bincount(flat, minlength=geo.width * geo.height).reshape(geo.shape)
    return counts.astype(np.int32), int((~ok).sum())


def density_probability(counts: np.ndarray, probabilities: tuple[float, ...]) -> np.ndarray:
    """Eq. 5.3: rho = 1/10, 2/5, 7/10 for 1, 2, 3 points, 1 for more (0 for none)."""
    lut = np.array((0.0, *probabilities))
    return lut[np.minimum(counts, len(probabilities))]


class OccupancyMap:
    """Occupancy grid in the map frame; ``version`` increases whenever the map changes."""

    def __init__(self, grid: GridConfig, raycast: RaycastConfig) -> None:
        self.cfg = grid
        self.raycast = raycast
        self.geometry = GridGeometry.from_config(grid)
        self.counts = np.zeros(self.geometry.shape, dtype=np.int32)
        self.free = np.zeros(self.geometry.shape, dtype=bool)
        self.points = np.zeros((0, 3))
        self.points_outside = 0
        self.version = 0
        self._table = table_for(self.geometry)
        self._fov = fov_offsets_deg(raycast.fov_deg, raycast.ray_step_deg)
        self._lut_obstacle = self._obstacle_lut()
        self._obstacle = np.zeros(self.geometry.shape, dtype=bool)

    def _obstacle_lut(self) -> np.ndarray:
        probs = density_probability(np.arange(len(self.cfg.density_probabilities) + 1),
                                    self.cfg.density_probabilities)
        return probs > self.cfg.occupied_threshold

    # --- layers -------------------------------------------------------------------------------
    @property
    def obstacle(self) -> np.ndarray:
        """Cells whose eq. 5.3 probability exceeds ``occupied_threshold`` (read-only view)."""
        return self._obstacle

    @property
    def known_free(self) -> np.ndarray:
        """Known cells that are not obstacles (free, or with too few points to be one)."""
        return ~self.unknown & ~self._obstacle

    @property
    def unknown(self) -> np.ndarray:
        """Cells with no point and never seen free (value -1)."""
        return (self.counts == 0) & ~self.free

    def data(self) -> np.ndarray:
        """``nav_msgs/OccupancyGrid`` values (H, W) int8: 0-100 occupancy, -1 unknown."""
        prob = density_probability(self.counts, self.cfg.density_probabilities)
        out = np.rint(prob * 100).astype(np.int8)
        out[self.unknown] = UNKNOWN
        return out

    def to_msg(self, header: Header) -> OccupancyGrid:
        g = self.geometry
        data = self.data().ravel()
        data.setflags(write=False)
        return OccupancyGrid(header, g.resolution_m, g.width, g.height, g.origin_xy, data)

    # --- updates ------------------------------------------------------------------------------
    def set_points(self, points: np.ndarray) -> bool:
        """Replace the obstacle layer by the density of the (filtered) cloud; True if changed."""
        self.points = np.asarray(points, dtype=float).reshape(-1, 3)
        counts, self.points_outside = point_counts(self.points[:, :2], self.geometry)
        obstacle = self._lut_obstacle[np.minimum(counts, len(self._lut_obstacle) - 1)]
        changed = not np.array_equal(counts, self.counts)
        self.counts, self._obstacle = counts, obstacle
        self.version += changed
        return changed

    def integrate_view(self, pose: DronePose) -> bool:
        """Ray-cast the camera's field of view from ``pose`` (Algorithm 2 rays, one per
        degree); True if new cells became free. A pose outside the grid gives nothing."""
        start = self.geometry.cell_of(pose.x, pose.y)
        if not self.geometry.inside(*start):
            return False
        rows, cols, inside = ray_cells(
            self._table, self.geometry, start, ray_directions(pose.yaw_deg, self._fov),
            self._max_cells(),
        )
        fr, fc = free_cells_from_rays(self._obstacle, rows, cols, inside)
        changed = bool((~self.free[fr, fc]).any())
        self.free[fr, fc] = True
        self.version += changed
        return changed

    def _max_cells(self) -> int | None:
        if self.raycast.max_range_m is None:
            return None
        return int(self.raycast.max_range_m / self.geometry.resolution_m)

    def rescale(self, fixed: tuple[float, float, float], factor: float) -> None:
        """§5.2.4: move the free layer and the stored cloud about the fixed point."""
        self.free = rescale_layer(self.free, self.geometry, fixed[:2], factor)
        self.set_points(rescale_points(self.points, fixed, factor))
        self.version += 1
