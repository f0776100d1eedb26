"""The occupancy grid (thesis §5.2.2): point density for obstacles, ray casting for free space.

Layers: ``counts`` (filtered map points per cell) and ``point_height`` (the highest of them,
spread to the neighbours), both recomputed from the *whole* current cloud on every update, so
bundle-adjustment moves of points are followed exactly; and ``free`` (accumulated from the
rays cast at every pose). A cell is an obstacle when its density probability (eq. 5.3)
exceeds the threshold (1/3); an obstacle always wins over free. A cell is known when it is an
obstacle or was seen free: one or two points below the threshold are no evidence either way.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from monoexplore.explore.config import FreeSpaceMode, GridConfig, RaycastConfig
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.raycast import (
    fov_offsets_deg,
    free_cells_from_rays,
    point_ray_free_cells,
    points_in_view,
    ray_cells,
    ray_directions,
    table_for,
)
from monoexplore.explore.rescale import rescale_layer, rescale_points
from monoexplore.explore.visited import disc_mask
from monoexplore.messages import Header, OccupancyGrid

UNKNOWN = -1


def unknown_gaps(unknown: np.ndarray, obstacle: np.ndarray, width_cells: int,
                 min_seam_cells: int = 5) -> np.ndarray:
    """(ours, issue 11) Unknown cells in gaps at most ``width_cells`` wide between known cells.

    Rays and floor points prove free space in streaks, with one-cell unknown seams between
    them; a path clearance to *every* unknown cell turns a floor proven in streaks into a
    maze the planner cannot cross (gen-1007: 477 reachable cells, 1205 without the seams).
    A cell is a gap when no ``(w+1) x (w+1)`` window of unknown cells holds it (a
    morphological opening; outside the grid counts as unknown), it does not touch an
    obstacle cell (an obstacle's unproven rim stays unknown), and its seam (8-connected
    such cells) has at least ``min_seam_cells`` cells: a short remnant may be the footprint
    of a thin plain pillar whose rim rays have proven. The published grid keeps them
    unknown; only the planner may cross them.
    """
    if width_cells <= 0:
        return np.zeros_like(unknown, dtype=bool)
    k = np.ones((width_cells + 1, width_cells + 1), np.uint8)
    u = unknown.astype(np.uint8)
    # an opening with the outside counted as unknown (a padded border of w + 1 cells)
    pad = width_cells + 1
    up = cv2.copyMakeBorder(u, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=1)
    w = width_cells
    # windows by their top-left cell, then each cell of a full window (erode at anchor 0,
    # dilate at anchor w: OpenCV does not mirror a kernel, so an even one needs both anchors)
    full = cv2.erode(up, k, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=1)
    kept = cv2.dilate(full, k, anchor=(w, w), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    kept = kept[pad:-pad, pad:-pad].astype(bool)
    near_obstacle = cv2.dilate(obstacle.astype(np.uint8), np.ones((3, 3), np.uint8),
                               borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    thin = (unknown & ~kept & ~near_obstacle).astype(np.uint8)
    # a seam runs on; what is left of a thin plain pillar's footprint (r 0.15 m: 1-4 cells
    # that no 2 x 2 window holds, once rays beside it proved its rim) does not
    _, labels, stats, _ = cv2.connectedComponentsWithStats(thin, connectivity=8)
    long = stats[:, cv2.CC_STAT_AREA] >= min_seam_cells
    long[0] = False
    return long[labels]


def point_counts(points_xy: np.ndarray, geo: GridGeometry) -> tuple[np.ndarray, int]:
    """Points per cell (H, W) and how many points fell outside the grid."""
    rc = geo.cells_of(points_xy)
    ok = geo.inside(rc[:, 0], rc[:, 1])
    flat = rc[ok, 0] * geo.width + rc[ok, 1]
    counts = np.bincount(flat, minlength=geo.width * geo.height).reshape(geo.shape)
    return counts.astype(np.int32), int((~ok).sum())


def point_height_layer(
    points: np.ndarray, geo: GridGeometry, floor_m: float, dilation_cells: int
) -> np.ndarray:
    """(H, W) height of the highest point per cell, at least ``floor_m`` where there is one
    (-inf where none), grey-dilated over ``dilation_cells`` so sparse faces have no gaps.

    Objects stand on the floor, so a point at height h in a cell means something fills that
    cell from ``floor_m`` (the free-marking ceiling) up to at least h.
    """
    out = np.full(geo.shape, -np.inf)
    rc = geo.cells_of(points[:, :2])
    ok = geo.inside(rc[:, 0], rc[:, 1])
    np.maximum.at(out, (rc[ok, 0], rc[ok, 1]), np.maximum(points[ok, 2], floor_m))
    if dilation_cells > 0:
        kernel = np.ones((2 * dilation_cells + 1,) * 2, dtype=np.uint8)
        out = cv2.dilate(out, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    return out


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
        self.free = np.zeros(self.geometry.shape, dtype=bool)  # navigable: nothing tall
        self.floor_proven = np.zeros(self.geometry.shape, dtype=bool)  # nothing above the floor
        self.looks = np.zeros(self.geometry.shape, dtype=np.uint16)  # close views of a cell
        self.points = np.zeros((0, 3))
        self.ray_points = np.zeros((0, 3))
        self.point_height = np.full(self.geometry.shape, -np.inf)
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
        """Cells seen free that are not obstacles (they may hold one or two points)."""
        return self.free & ~self._obstacle

    @property
    def unknown(self) -> np.ndarray:
        """Cells neither an obstacle nor ever seen free (value -1)."""
        return ~self.free & ~self._obstacle

    def data(self) -> np.ndarray:
        """``nav_msgs/OccupancyGrid`` values (H, W) int8: 0-100 occupancy, -1 unknown."""
        prob = density_probability(self.counts, self.cfg.density_probabilities)
        out = np.rint(prob * 100).astype(np.int8)
        out[self.unreported] = UNKNOWN
        return out

    @property
    def unreported(self) -> np.ndarray:
        """Cells the published grid calls unknown: not an obstacle and not proven empty down to
        ``raycast.report_max_height_m`` (issue 11: low plain furniture is never reported free,
        though the drone may fly over it)."""
        return ~self.floor_proven & ~self._obstacle

    def to_msg(self, header: Header) -> OccupancyGrid:
        g = self.geometry
        data = self.data().ravel()
        data.setflags(write=False)
        return OccupancyGrid(header, g.resolution_m, g.width, g.height, g.origin_xy, data)

    # --- updates ------------------------------------------------------------------------------
    def set_points(self, points: np.ndarray, ray_points: np.ndarray | None = None) -> bool:
        """Replace the obstacle layers by the (filtered) cloud; ``ray_points`` (default: the
        same) are the ends of point rays, floor points included. True if the grid changed."""
        self.points = np.asarray(points, dtype=float).reshape(-1, 3)
        rays = self.points if ray_points is None else ray_points
        self.ray_points = np.asarray(rays, dtype=float).reshape(-1, 3)
        rc = self.raycast
        self.point_height = point_height_layer(self.points, self.geometry,
                                               rc.clear_max_height_m, rc.block_dilation_cells)
        counts, self.points_outside = point_counts(self.points[:, :2], self.geometry)
        obstacle = self._lut_obstacle[np.minimum(counts, len(self._lut_obstacle) - 1)]
        changed = not np.array_equal(counts, self.counts)
        self.counts, self._obstacle = counts, obstacle
        self.version += changed
        return changed

    def integrate_view(self, pose: DronePose, seen: np.ndarray | None = None) -> bool:
        """Ray-cast the camera's field of view from ``pose`` (``raycast.mode``); True if new
        cells became free. A pose outside the grid gives nothing. ``seen``: the points this
        camera measured (point rays end only there: true lines of sight, issue 11); without
        it, point rays run to every map point in the view wedge."""
        start = self.geometry.cell_of(pose.x, pose.y)
        if not self.geometry.inside(*start):
            return False
        if self.raycast.mode is FreeSpaceMode.FOV_RAYS:
            fr, fc = self._fov_ray_cells(pose, start, self._obstacle, self._max_cells())
            self.floor_proven[fr, fc] = True  # the thesis's rays: free is free
        else:
            fr, fc, z = self._point_ray_cells(pose, seen)
            low = z <= self.raycast.report_max_height_m
            self.floor_proven[fr[low], fc[low]] = True
            if self.raycast.near_range_m > 0:
                nr, nc = self._fov_ray_cells(pose, start, np.isfinite(self.point_height)
                                             | self._obstacle, self._near_cells())
                fr, fc = np.concatenate([fr, nr]), np.concatenate([fc, nc])
        changed = bool((~self.free[fr, fc]).any())
        self.free[fr, fc] = True
        self.version += changed
        return changed

    def prove_floor(self, x: float, y: float, radius_m: float) -> None:
        """Cells whose centres lie within ``radius_m`` of (x, y) are empty to the floor."""
        disc = disc_mask(self.geometry, np.array([[x, y]]), radius_m)
        if disc.any():
            self.free |= disc
            self.floor_proven |= disc
            self.version += 1

    def free_run_m(self, pose: DronePose, max_m: float) -> float:
        """Length of the navigable run from the pose's cell along its heading (Algorithm 2
        ray), at most ``max_m``; 0 off the grid."""
        start = self.geometry.cell_of(pose.x, pose.y)
        if not self.geometry.inside(*start):
            return 0.0
        n = int(max_m / self.geometry.resolution_m)
        rows, cols, inside = ray_cells(self._table, self.geometry, start,
                                       ray_directions(pose.yaw_deg, np.zeros(1)), n)
        ok = (self.free[rows, cols] & ~self._obstacle[rows, cols] & inside)[0, 1:]
        run = int(np.argmin(ok)) if not ok.all() else len(ok)
        return min(run * self.geometry.resolution_m, max_m)

    def withdraw_wedge(self, pose: DronePose, from_m: float, to_m: float, half_deg: float
                       ) -> None:
        """Cells between ``from_m`` and ``to_m`` within ``half_deg`` of the heading are no
        longer free (nor proven to the floor)."""
        xs, ys = self.geometry.centres()
        dx, dy = xs - pose.x, ys - pose.y
        r = np.hypot(dx, dy)
        bearing = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - pose.yaw))))
        cut = (r >= from_m) & (r <= to_m) & (bearing <= math.radians(half_deg))
        self.free[cut] = self.floor_proven[cut] = False
        self.version += 1

    def count_looks(self, pose: DronePose, range_m: float) -> None:
        """(ours, issue 11) Every cell on the thesis's 81 rays within ``range_m``, up to the
        first obstacle, was in close view once more: an unknown cell looked at often without
        becoming free or occupied shows nothing to map (a plain surface)."""
        start = self.geometry.cell_of(pose.x, pose.y)
        if not self.geometry.inside(*start):
            return
        n = int(range_m / self.geometry.resolution_m)
        fr, fc = self._fov_ray_cells(pose, start, self._obstacle, n)
        cells = np.unique(fr * self.geometry.width + fc)
        flat = self.looks.reshape(-1)
        flat[cells] = np.minimum(flat[cells].astype(np.int64) + 1, 65535).astype(np.uint16)

    def _fov_ray_cells(self, pose: DronePose, start: tuple[int, int], obstacle: np.ndarray,
                       max_free_cells: int | None):
        """Thesis §5.2.2: 81 Algorithm 2 rays, free up to the first ``obstacle`` cell (and
        at most ``max_free_cells`` from the drone)."""
        rows, cols, inside = ray_cells(
            self._table, self.geometry, start, ray_directions(pose.yaw_deg, self._fov),
            self._max_cells(),
        )
        return free_cells_from_rays(obstacle, rows, cols, inside, max_free_cells)

    def _near_cells(self) -> int:
        return int(self.raycast.near_range_m / self.geometry.resolution_m)

    def _point_ray_cells(self, pose: DronePose, seen: np.ndarray | None = None):
        """Ours: 3-D rays from the camera to the low map points in view (see raycast.py)."""
        rc, cam = self.raycast, (pose.x, pose.y, pose.z)
        ends = self.ray_points if seen is None else np.asarray(seen, dtype=float).reshape(-1, 3)
        pts = ends[(ends[:, 2] <= rc.clear_max_height_m) & (ends[:, 2] >= rc.floor_min_m)]
        pts = pts[points_in_view(pts, cam, pose.yaw, rc.fov_deg / 2, rc.vertical_half_fov_deg,
                                 rc.max_range_m)]
        if len(pts) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
        return point_ray_free_cells(self.point_height, self.geometry, cam, pts,
                                    rc.clear_max_height_m, rc.block_margin_m,
                                    rc.end_margin_cells)

    def _max_cells(self) -> int | None:
        if self.raycast.max_range_m is None:
            return None
        return int(self.raycast.max_range_m / self.geometry.resolution_m)

    def rescale(self, fixed: tuple[float, float, float], factor: float) -> None:
        """§5.2.4: move the free layer and the stored cloud about the fixed point."""
        self.free = rescale_layer(self.free, self.geometry, fixed[:2], factor)
        self.floor_proven = rescale_layer(self.floor_proven, self.geometry, fixed[:2], factor)
        self.looks = rescale_layer(self.looks, self.geometry, fixed[:2], factor)
        self.set_points(rescale_points(self.points, fixed, factor),
                        rescale_points(self.ray_points, fixed, factor))
        self.version += 1
