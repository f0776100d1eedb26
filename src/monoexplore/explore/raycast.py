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
    obstacle: np.ndarray, rows: np.ndarray, cols: np.ndarray, inside: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """§5.2.2: cells before the first obstacle of a ray are free; a ray that hits nothing
    inside the grid gives no information (Fig. 5.4: a clean wall is invisible)."""
    hits = obstacle[rows, cols] & inside
    hit, first = first_true(hits)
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
