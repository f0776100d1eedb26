"""Bresenham rays (thesis Algorithm 2) and free-space ray casting (§5.2.2).

``bresenham_line`` is Algorithm 2 itself, generalised to every octant, kept readable. The hot
path never calls it: :class:`RayTable` holds the same lines for every integer degree, computed
once in closed form (:func:`bresenham_minor_steps`), so casting 81 rays is a few array
gathers. Tests check the table against Algorithm 2 and both against an exact-rational line.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from monoexplore.explore.grid import GridGeometry

_OUTSIDE = 1 << 20  # padding offset that lands any ray cell outside any grid


def bresenham_line(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """Algorithm 2: cells of the line (x0, y0) -> (x1, y1), both ends included.

    The thesis gives the first octant (0 <= dy <= dx); the other octants swap and mirror the
    axes. Ties (the true line exactly half-way) keep the minor coordinate (``D > 0`` strict).
    """
    dx, dy = abs(x1 - x0), abs(y1 - y0)
    sx, sy = (1 if x1 >= x0 else -1), (1 if y1 >= y0 else -1)
    steep = dy > dx
    if steep:
        dx, dy = dy, dx
    d = 2 * dy - dx
    minor = 0
    line = [(x0, y0)]
    for major in range(1, dx + 1):
        if d > 0:
            minor += 1
            d += 2 * dy - 2 * dx
        else:
            d += 2 * dy
        mx, my = (minor, major) if steep else (major, minor)
        line.append((x0 + sx * mx, y0 + sy * my))
    return line


def bresenham_minor_steps(n_major: int, d_major: int, d_minor: int) -> np.ndarray:
    """Closed form of Algorithm 2's minor coordinate: ``ceil((2 i dm - dM) / (2 dM))``.

    ``i = 0..n_major``; ``d_major >= d_minor >= 0``. Integer arithmetic, so it is exact.
    """
    i = np.arange(n_major + 1, dtype=np.int64)
    if d_major == 0:
        return np.zeros_like(i)
    return -((d_major - 2 * i * d_minor) // (2 * d_major))


def line_offsets(dx: int, dy: int) -> np.ndarray:
    """(n, 2) (dx, dy) offsets of the Bresenham line from (0, 0) to (dx, dy), vectorised."""
    adx, ady = abs(dx), abs(dy)
    sx, sy = (1 if dx >= 0 else -1), (1 if dy >= 0 else -1)
    n = max(adx, ady)
    major = np.arange(n + 1, dtype=np.int64)
    minor = bresenham_minor_steps(n, n, min(adx, ady))
    if ady > adx:
        return np.stack([sx * minor, sy * major], axis=1)
    return np.stack([sx * major, sy * minor], axis=1)


@dataclass(frozen=True, slots=True)
class RayTable:
    """Bresenham offsets for the 360 integer-degree directions, padded to a common length.

    ``drow[k, i]`` / ``dcol[k, i]`` is cell i of the ray at k degrees (CCW from map x);
    past a ray's end the padding lands outside the grid.
    """

    drow: np.ndarray  # (360, length) int32
    dcol: np.ndarray  # (360, length) int32

    @property
    def length(self) -> int:
        return int(self.drow.shape[1])


@functools.lru_cache(maxsize=16)
def ray_table(length_cells: int) -> RayTable:
    """The table for rays of ``length_cells`` cells (cached: it depends on nothing else)."""
    drow = np.full((360, length_cells + 1), _OUTSIDE, dtype=np.int32)
    dcol = np.full((360, length_cells + 1), _OUTSIDE, dtype=np.int32)
    for k in range(360):
        a = math.radians(k)
        off = line_offsets(round(length_cells * math.cos(a)), round(length_cells * math.sin(a)))
        dcol[k, : len(off)] = off[:, 0]
        drow[k, : len(off)] = off[:, 1]
    drow.setflags(write=False)
    dcol.setflags(write=False)
    return RayTable(drow, dcol)


def table_for(geometry: GridGeometry) -> RayTable:
    """A table long enough to cross the whole grid from any cell."""
    return ray_table(math.ceil(math.hypot(geometry.width, geometry.height)) + 1)


def ray_directions(yaw_deg: float, offsets_deg: np.ndarray) -> np.ndarray:
    """Integer directions (0..359) of rays at ``yaw + offset``, rounded to the table's degrees."""
    return np.mod(np.rint(yaw_deg + np.asarray(offsets_deg, dtype=float)), 360).astype(np.int64)


def fov_offsets_deg(fov_deg: float, step_deg: float) -> np.ndarray:
    """Ray offsets from -fov/2 to +fov/2 in ``step_deg`` steps (thesis: 81 rays for 80 deg)."""
    half = fov_deg / 2.0
    n = math.floor(half / step_deg + 1e-9)
    return np.arange(-n, n + 1) * step_deg


def ray_cells(
    table: RayTable,
    geometry: GridGeometry,
    start: tuple[int, int],
    dirs: np.ndarray,
    max_cells: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, cols and inside-mask (k, length) of the rays ``dirs`` from cell ``start``.

    Outside cells are clipped to a valid index (so gathers are safe) and flagged in the mask.
    A straight ray leaves the rectangular grid once, so ``inside`` is a prefix of each ray.
    Every ray has left the grid after ``max(distance to the farthest edge) + 1`` steps (a
    Bresenham step advances the major axis by one cell), so longer columns are not gathered.
    """
    r0, c0 = start
    n = max(r0, geometry.height - 1 - r0, c0, geometry.width - 1 - c0) + 2
    if max_cells is not None:
        n = min(n, max_cells + 1)
    rows = table.drow[dirs, :n] + r0
    cols = table.dcol[dirs, :n] + c0
    inside = (rows >= 0) & (rows < geometry.height) & (cols >= 0) & (cols < geometry.width)
    np.clip(rows, 0, geometry.height - 1, out=rows)
    np.clip(cols, 0, geometry.width - 1, out=cols)
    return rows, cols, inside


def first_true(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row: whether any entry is true, and the index of the first one (0 if none)."""
    return mask.any(axis=1), mask.argmax(axis=1)


def free_cells_from_rays(
    obstacle: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    inside: np.ndarray,
    max_free_cells: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """§5.2.2: cells before the first obstacle of a ray are free; a ray that hits nothing
    inside the grid gives no information (Fig. 5.4: a clean wall is invisible). With
    ``max_free_cells`` only the first cells of a ray (after the start) can become free."""
    hits = obstacle[rows, cols] & inside
    hit, first = first_true(hits)
    if max_free_cells is not None:
        first = np.minimum(first, max_free_cells + 1)
    idx = np.arange(rows.shape[1])
    free = hit[:, None] & (idx[None, :] < first[:, None])
    return rows[free], cols[free]


def lines_of_sight_hit(
    obstacle: np.ndarray,
    table: RayTable,
    geometry: GridGeometry,
    start: tuple[int, int],
    max_cells: int | None = None,
) -> np.ndarray:
    """For every integer degree, whether the line of sight from ``start`` meets an obstacle."""
    rows, cols, inside = ray_cells(table, geometry, start, np.arange(360), max_cells)
    return (obstacle[rows, cols] & inside).any(axis=1)


# --- 3-D point rays (ours; docs/explore.md "Free space from point rays") ----------------------
def bresenham_fan(
    start: tuple[int, int], ends: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Algorithm 2 from one cell to many: rows, cols (N, L) and step counts n (N,).

    Line k's cells are ``(rows[k, i], cols[k, i])`` for ``i = 0..n[k]`` (both ends included);
    entries past ``n[k]`` are padding. Same closed form as :func:`bresenham_minor_steps`.
    """
    ends = np.asarray(ends, dtype=np.int64).reshape(-1, 2)
    dr, dc = ends[:, 0] - start[0], ends[:, 1] - start[1]
    d_major = np.maximum(np.abs(dr), np.abs(dc))
    d_minor = np.minimum(np.abs(dr), np.abs(dc))
    i = np.arange(int(d_major.max(initial=0)) + 1)[None, :]
    dm_safe = np.maximum(d_major, 1)[:, None]
    minor = -((dm_safe - 2 * i * d_minor[:, None]) // (2 * dm_safe))
    steep = (np.abs(dr) > np.abs(dc))[:, None]
    rows = start[0] + np.where(dr >= 0, 1, -1)[:, None] * np.where(steep, i, minor)
    cols = start[1] + np.where(dc >= 0, 1, -1)[:, None] * np.where(steep, minor, i)
    return rows, cols, d_major


def points_in_view(
    points: np.ndarray,
    camera_xyz: tuple[float, float, float],
    yaw: float,
    half_fov_deg: float,
    vertical_half_fov_deg: float,
    max_range_m: float | None,
) -> np.ndarray:
    """Mask of the points inside the camera's view wedge: bearing within ``half_fov_deg`` of
    the yaw, elevation angle within ``vertical_half_fov_deg``, range within ``max_range_m``."""
    d = points - np.asarray(camera_xyz, dtype=float)
    rng = np.hypot(d[:, 0], d[:, 1])
    bearing = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - yaw)))
    elevation = np.arctan2(d[:, 2], rng)
    ok = (np.abs(bearing) <= math.radians(half_fov_deg) + 1e-9) & (rng > 0.0)
    ok &= np.abs(elevation) <= math.radians(vertical_half_fov_deg) + 1e-9
    return ok if max_range_m is None else ok & (rng <= max_range_m)


def point_ray_free_cells(
    point_height: np.ndarray,
    geometry: GridGeometry,
    camera_xyz: tuple[float, float, float],
    ends_xyz: np.ndarray,
    clear_max_height_m: float,
    block_margin_m: float,
    end_margin_cells: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells the 3-D segments camera -> ``ends_xyz`` prove empty (our extension of §5.2.2),
    and the height at which the segment crossed each (nothing taller stands there).

    Along segment k the height is z_i = z_c + (i / n_k)(z_k - z_c) at Bresenham cell i. The
    segment stops at the first inner cell where it runs below ``point_height`` (the highest map
    point standing there, -inf if none) + ``block_margin_m``, or leaves the grid: it could not
    have passed there. Before that, a cell is free where z_i <= ``clear_max_height_m`` and
    i <= n_k - ``end_margin_cells``: no floor-standing object taller than z_i is in it.
    """
    start = geometry.cell_of(camera_xyz[0], camera_xyz[1])
    rows, cols, n = bresenham_fan(start, geometry.cells_of(ends_xyz[:, :2]))
    i = np.arange(rows.shape[1])[None, :]
    on_ray = i <= n[:, None]
    inside = geometry.inside(rows, cols)
    np.clip(rows, 0, geometry.height - 1, out=rows)
    np.clip(cols, 0, geometry.width - 1, out=cols)
    z = camera_xyz[2] + i / np.maximum(n, 1)[:, None] * (ends_xyz[:, 2:3] - camera_xyz[2])
    inner = on_ray & (i > 0) & (i < n[:, None])
    blocked = (inner & (z < point_height[rows, cols] + block_margin_m)) | (on_ray & ~inside)
    hit, first = first_true(blocked)
    stop = np.where(hit, first, rows.shape[1])[:, None]
    free = (i < stop) & (z <= clear_max_height_m) & (i <= (n - end_margin_cells)[:, None])
    return rows[free], cols[free], z[free]
