"""True floor plans: a room rasterized on a grid for evaluation (DESIGN.md §5).

Grid layout follows ``nav_msgs/OccupancyGrid``: rows are y, columns are x, ``origin_xy`` is the
corner of cell (row 0, col 0) and cell (r, c) covers ``origin + [c, c+1) x [r, r+1)`` times the
resolution. The grid may live in any frame rigidly related to the world frame (e.g. the drone's
``map`` frame: origin at the take-off position, x along the take-off yaw) through a 3x3
homogeneous ``transform`` world -> grid frame; the room itself is always evaluated in world
coordinates, so the result is exact whatever the frame.

Only the flight slice [z_min, z_max] counts: an obstacle is an obstacle iff its height reaches
into the slice (``height > z_min``; every obstacle starts at the floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monoexplore.world import geometry as geo
from monoexplore.world.room import BoxObstacle, CylinderObstacle, Room


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """Boolean layers (H, W) of the room in the grid frame (read-only arrays).

    ``inside``: cell centre inside the outline. ``occupied``: outside the outline, or centre
    inside an obstacle footprint in the flight slice. ``surface``: cells containing a point of
    a wall line or of the footprint boundary of an obstacle in the slice (cells half-open as in
    :meth:`world_to_cell`, so a line lying on a grid line marks one row of cells, not two).
    ``textured_surface``: the part of ``surface`` whose texture is not ``plain``.
    """

    resolution_m: float
    origin_xy: tuple[float, float]
    inside: np.ndarray
    occupied: np.ndarray
    surface: np.ndarray
    textured_surface: np.ndarray
    transform: np.ndarray  # 3x3, world -> grid frame
    frame_id: str = "world"
    z_min_m: float = 0.2
    z_max_m: float = 2.1

    @property
    def shape(self) -> tuple[int, int]:
        return self.inside.shape

    @property
    def free(self) -> np.ndarray:
        """Cells inside the outline and not occupied by an obstacle in the slice."""
        return self.inside & ~self.occupied

    def cell_centers(self) -> np.ndarray:
        """Cell centres (H, W, 2) in the grid frame, [..., 0] = x, [..., 1] = y."""
        return cell_centers(self.origin_xy, self.resolution_m, self.shape)

    def cell_centers_world(self) -> np.ndarray:
        """Cell centres (H, W, 2) in the world frame."""
        c = self.cell_centers().reshape(-1, 2)
        return apply_transform(np.linalg.inv(self.transform), c).reshape(*self.shape, 2)

    def frame_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) int arrays of the cells containing grid-frame points (N, 2); may be out
        of bounds (see :meth:`in_bounds`)."""
        p = geo.as_points(xy, 2, "xy")
        idx = np.floor((p - np.asarray(self.origin_xy)) / self.resolution_m).astype(np.int64)
        return idx[:, 1], idx[:, 0]

    def world_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) int arrays of the cells containing world-frame points (N, 2)."""
        return self.frame_to_cell(apply_transform(self.transform, geo.as_points(xy, 2, "xy")))

    def in_bounds(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        h, w = self.shape
        return (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)


def make_transform_2d(x: float, y: float, yaw: float) -> np.ndarray:
    """3x3 homogeneous transform T_a_b of a frame b at (x, y, yaw) in frame a."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def world_to_map_transform(takeoff_xy: tuple[float, float], takeoff_yaw: float) -> np.ndarray:
    """T_map_world (DESIGN §1): the map frame has its origin at the take-off position and its x
    axis along the take-off yaw. Pass it as ``transform`` to rasterize in the map frame."""
    return np.linalg.inv(make_transform_2d(takeoff_xy[0], takeoff_xy[1], takeoff_yaw))


def apply_transform(T: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply a 3x3 homogeneous 2-D transform to points (N, 2)."""
    return xy @ T[:2, :2].T + T[:2, 2]


def cell_centers(origin_xy, resolution_m: float, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    xs = origin_xy[0] + (np.arange(w) + 0.5) * resolution_m
    ys = origin_xy[1] + (np.arange(h) + 0.5) * resolution_m
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], axis=-1)


def rasterize_room(
    room: Room,
    resolution_m: float,
    z_min_m: float = 0.2,
    z_max_m: float = 2.1,
    margin_m: float = 0.5,
    *,
    transform: np.ndarray | None = None,
    origin_xy: tuple[float, float] | None = None,
    shape: tuple[int, int] | None = None,
    frame_id: str | None = None,
) -> FloorPlan:
    """Rasterize ``room`` at ``resolution_m`` in the frame given by ``transform`` (world ->
    grid frame, rigid; identity by default). Without ``origin_xy``/``shape`` the grid covers
    the outline plus ``margin_m`` on every side; with them the grid is exactly that."""
    T = _check_args(resolution_m, z_min_m, z_max_m, margin_m, transform)
    origin, shape = _grid_extent(room, T, resolution_m, margin_m, origin_xy, shape)
    centres = apply_transform(
        np.linalg.inv(T), cell_centers(origin, resolution_m, shape).reshape(-1, 2)
    )
    inside = geo.point_in_polygon(centres, room.outline).reshape(shape)
    in_slice = [o for o in room.obstacles if o.height > z_min_m]
    blocked = np.zeros(len(centres), bool)
    for o in in_slice:
        blocked |= geo.footprint_contains(o, centres)
    grid = _Grid(origin, resolution_m, shape)
    surface = np.zeros(shape, bool)
    textured = np.zeros(shape, bool)
    for mask, texture in _surface_masks(room, in_slice, T, grid, z_min_m):
        surface |= mask
        if texture.has_features:
            textured |= mask
    layers = [inside, ~inside | blocked.reshape(shape), surface, textured]
    for a in layers:
        a.flags.writeable = False
    return FloorPlan(
        resolution_m,
        (float(origin[0]), float(origin[1])),
        *layers,
        transform=T,
        frame_id=frame_id or ("world" if transform is None else "grid"),
        z_min_m=z_min_m,
        z_max_m=z_max_m,
    )


def _check_args(resolution_m, z_min_m, z_max_m, margin_m, transform) -> np.ndarray:
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"rasterize_room: resolution_m must be positive, got {resolution_m!r}")
    if not (math.isfinite(z_min_m) and math.isfinite(z_max_m) and 0 <= z_min_m < z_max_m):
        raise ValueError(f"rasterize_room: need 0 <= z_min_m < z_max_m, got {z_min_m}, {z_max_m}")
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"rasterize_room: margin_m must be >= 0, got {margin_m!r}")
    T = np.eye(3) if transform is None else np.asarray(transform, dtype=float)
    if T.shape != (3, 3) or not np.all(np.isfinite(T)):
        raise ValueError(f"rasterize_room: transform must be a finite 3x3 matrix, got {T.shape}")
    R = T[:2, :2]
    rigid = np.allclose(R.T @ R, np.eye(2), atol=1e-9) and np.linalg.det(R) > 0
    if not rigid or not np.allclose(T[2], [0.0, 0.0, 1.0]):
        raise ValueError(
            "rasterize_room: transform must be a rigid 2-D transform (rotation + translation)"
        )
    return T


def _grid_extent(room, T, res, margin, origin_xy, shape):
    corners = apply_transform(T, np.asarray(room.outline, dtype=float))
    lo, hi = corners.min(axis=0) - margin, corners.max(axis=0) + margin
    origin = np.asarray(lo if origin_xy is None else origin_xy, dtype=float)
    if origin.shape != (2,) or not np.all(np.isfinite(origin)):
        raise ValueError(f"rasterize_room: origin_xy must be two finite numbers, got {origin_xy!r}")
    if shape is None:
        w, h = np.maximum(np.ceil((hi - origin) / res - 1e-9), 1).astype(int)
        shape = (int(h), int(w))
    if len(shape) != 2 or min(shape) < 1 or any(int(s) != s for s in shape):
        raise ValueError(
            f"rasterize_room: shape must be two positive ints (rows, cols), got {shape!r}"
        )
    return origin, (int(shape[0]), int(shape[1]))


@dataclass(frozen=True)
class _Grid:
    origin: np.ndarray
    res: float
    shape: tuple[int, int]

    def mark(self, points: np.ndarray) -> np.ndarray:
        """Mask of the (half-open) cells containing the points (N, 2); outside ones dropped."""
        mask = np.zeros(self.shape, bool)
        idx = np.floor((points - self.origin) / self.res).astype(np.int64)
        h, w = self.shape
        ok = (idx[:, 0] >= 0) & (idx[:, 0] < w) & (idx[:, 1] >= 0) & (idx[:, 1] < h)
        mask[idx[ok, 1], idx[ok, 0]] = True
        return mask

    def lines(self, lo: float, hi: float, axis: int) -> np.ndarray:
        """Coordinates of the grid lines x = const (axis 0) or y = const (axis 1) in [lo, hi]."""
        k0 = math.ceil((lo - self.origin[axis]) / self.res)
        k1 = math.floor((hi - self.origin[axis]) / self.res)
        return self.origin[axis] + np.arange(k0, k1 + 1) * self.res


def segment_cells(grid: _Grid, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Mask of the cells containing a point of segment p-q, exactly: the segment is cut at
    every grid-line crossing and each piece's midpoint (plus both ends) names its cell."""
    d = q - p
    ts = [np.array([0.0, 1.0])]
    for axis in (0, 1):
        if d[axis] != 0:
            lines = grid.lines(min(p[axis], q[axis]), max(p[axis], q[axis]), axis)
            ts.append((lines - p[axis]) / d[axis])
    t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
    t = np.concatenate([t, (t[:-1] + t[1:]) / 2])
    return grid.mark(p + t[:, None] * d)


def circle_cells(grid: _Grid, centre: np.ndarray, radius: float) -> np.ndarray:
    """Mask of the cells containing a point of the circle |x - centre| = radius, exactly: the
    circle is cut at every grid-line crossing and each arc's midpoint names its cell."""
    angles = [np.array([0.0, 2 * np.pi])]
    for axis, inverse in ((0, np.arccos), (1, np.arcsin)):
        lines = grid.lines(centre[axis] - radius, centre[axis] + radius, axis)
        a = inverse(np.clip((lines - centre[axis]) / radius, -1.0, 1.0))
        angles.append(np.concatenate([a, (np.pi if axis else 0.0) - a]))
    a = np.unique(np.mod(np.concatenate(angles), 2 * np.pi))
    a = np.concatenate([a, (a[:-1] + a[1:]) / 2, [(a[-1] + 2 * np.pi) / 2 + a[0] / 2]])
    return grid.mark(centre + radius * np.stack([np.cos(a), np.sin(a)], axis=1))


def _surface_masks(room: Room, in_slice, T: np.ndarray, grid: _Grid, z_min_m: float):
    """(mask, texture) for every wall edge and every obstacle in the slice, grid frame."""
    outline = apply_transform(T, np.asarray(room.outline, dtype=float))
    if room.ceiling > z_min_m:
        for i in range(room.n_edges):
            yield (
                segment_cells(grid, outline[i], outline[(i + 1) % room.n_edges]),
                room.edge_texture(i),
            )
    for o in in_slice:
        if isinstance(o, CylinderObstacle):
            centre = apply_transform(T, np.asarray([o.center], dtype=float))[0]
            yield circle_cells(grid, centre, o.radius), o.texture
        elif isinstance(o, BoxObstacle):
            corners = apply_transform(T, geo.footprint_polygon(o))
            mask = np.zeros(grid.shape, bool)
            for k in range(4):
                mask |= segment_cells(grid, corners[k], corners[(k + 1) % 4])
            yield mask, o.texture


__all__ = [
    "FloorPlan",
    "apply_transform",
    "make_transform_2d",
    "rasterize_room",
    "world_to_map_transform",
]
