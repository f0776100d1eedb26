"""Next target position (thesis §5.3.1): First-Fitting-Cell rays and utility functions.

Candidates come from FFC rays (Bresenham, one per degree) from the drone's cell, first over
the camera's field of view, then over the rest of the forward half-plane, then behind
(Fig. 5.8). ``forward_UF`` (eqs. 5.5-5.7) ranks the forward sets, ``backward_UF`` (eq. 5.8)
the rear one; a fixed circle is the fallback for dead ends (Fig. 5.11).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from monoexplore.explore.config import TargetConfig
from monoexplore.explore.distance import edt_fast
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.raycast import (
    RayTable,
    first_true,
    ray_cells,
    ray_directions,
    table_for,
)


class TargetKind(enum.StrEnum):
    FOV = "fov"  # light-grey partition of Fig. 5.8
    FORWARD = "forward"  # grey partition
    BACKWARD = "backward"  # dark-grey partition
    FALLBACK = "fallback"  # fixed circle (Fig. 5.11)
    NONE = "none"  # no safe cell anywhere: hover


@dataclass(frozen=True, slots=True)
class PlanningMaps:
    """A consistent snapshot of everything the decision reads (all (H, W), map frame)."""

    geometry: GridGeometry
    table: RayTable
    obstacle: np.ndarray  # bool
    known_free: np.ndarray  # bool: known and not an obstacle
    visited: np.ndarray  # bool
    no_explore: np.ndarray  # bool
    dist_obj_m: np.ndarray  # float, capped at the grid diagonal
    dist_unk_m: np.ndarray  # float, capped at the grid diagonal


@dataclass(frozen=True, slots=True)
class TargetChoice:
    kind: TargetKind
    row: int = -1
    col: int = -1
    utility: float = -1.0


def sector_offsets_deg(lo_deg: float, hi_deg: float) -> np.ndarray:
    """Integer ray offsets with ``lo < |gamma| <= hi`` (lo < 0 includes 0), ordered by |gamma|
    so that ties in utility go to the ray nearest the current heading."""
    mags = [m for m in range(0, 181) if lo_deg < m <= hi_deg]
    out: list[int] = []
    for m in mags:
        out += [m] if m in (0, 180) else [m, -m]
    return np.array(out, dtype=np.int64)


def forward_utility(d_obj: np.ndarray, d_unk: np.ndarray, cfg: TargetConfig) -> np.ndarray:
    """forward_UF, eqs. 5.5-5.6 with mu = 1 inside the grid (eq. 5.7 gives -1 outside).

    ``u = mu / |Delta_obj Delta_unk^2|``, ``Delta_x = |delta_x - theta_x|``. The printed
    ``u = mu`` when a Delta is zero would rank the ideal cell below its neighbours; we floor the
    denominator at ``utility_epsilon_m3`` instead, so the utility is continuous and maximal there.
    """
    dd_obj = np.abs(d_obj - cfg.theta_obj_m)
    dd_unk = np.abs(d_unk - cfg.theta_unk_m)
    return 1.0 / np.maximum(dd_obj * dd_unk**2, cfg.utility_epsilon_m3)


def backward_utility(d_obj: np.ndarray) -> np.ndarray:
    """backward_UF, eq. 5.8: ``u = mu |delta_obj|`` (mu where delta_obj = 0), mu = 1."""
    return np.where(d_obj != 0, np.abs(d_obj), 1.0)


def cell_masks(maps: PlanningMaps, cfg: TargetConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per cell: ``blocked`` (an FFC ray stops there: an obstacle, or unknown space if known
    free space is required) and ``fits`` (a First Fitting Cell: inside, not visited, at least
    ``safety_distance_m`` from any object, not a no-explore position, known free if required).
    """
    blocked = maps.obstacle
    fits = ~maps.visited & (maps.dist_obj_m >= cfg.safety_distance_m) & ~maps.no_explore
    fits &= ~maps.obstacle & (maps.dist_unk_m >= cfg.unknown_clearance_m)
    if cfg.require_known_free:
        blocked = blocked | (~maps.known_free & ~maps.visited)
        fits &= maps.known_free
    return blocked, fits


PATH_UNKNOWN_SKIP_M = 0.2  # the first metres of a path exempt from the unknown clearance


def path_blocked(
    maps: PlanningMaps, blocked_cell: np.ndarray, rows: np.ndarray, cols: np.ndarray,
    inside: np.ndarray, clearance_m: float, unknown_clearance_m: float = 0.0,
) -> np.ndarray:
    """Ray cells the drone may not fly through: outside, blocked, or closer to an object than
    ``clearance_m`` (to unknown space than ``unknown_clearance_m``) -- or than the start cell
    already is, so a drone left too close by a map change can still back away. The start
    cell itself never blocks."""
    r0, c0 = rows[0, 0], cols[0, 0]
    near = maps.dist_obj_m[rows, cols] < min(clearance_m, maps.dist_obj_m[r0, c0])
    if unknown_clearance_m > 0:  # beyond the drone's own 0.2 m (a fresh view's free wedge
        # is narrowest at the camera: its sides there are unknown by geometry alone). 0.5 m
        # let a path graze a wall corner 0.25 m out (gen-3, training: 3 contacts)
        unk = maps.dist_unk_m[rows, cols] < min(unknown_clearance_m, maps.dist_unk_m[r0, c0])
        unk[:, : round(PATH_UNKNOWN_SKIP_M / maps.geometry.resolution_m) + 1] = False
        near |= unk
    blocked = ~inside | blocked_cell[rows, cols] | near
    blocked[:, 0] = ~inside[:, 0]
    return blocked


def first_fitting_cells(
    maps: PlanningMaps,
    masks: tuple[np.ndarray, np.ndarray],
    start: tuple[int, int],
    dirs: np.ndarray,
    clearance_m: float,
    unknown_clearance_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """FFC: per ray, the nearest fitting cell before the ray is blocked or leaves the grid.

    Returns ``found`` (k,) and the (row, col) of each found cell.
    """
    blocked_cell, fits_cell = masks
    rows, cols, inside = ray_cells(maps.table, maps.geometry, start, dirs)
    blocked = path_blocked(maps, blocked_cell, rows, cols, inside, clearance_m,
                           unknown_clearance_m)
    _, first_block = first_true(blocked)
    idx = np.arange(rows.shape[1])
    fits = fits_cell[rows, cols] & inside & (idx[None, :] < first_block[:, None])
    found, first_fit = first_true(fits)
    k = np.arange(len(dirs))
    return found, rows[k, first_fit], cols[k, first_fit]


def _best(found, rows, cols, utility) -> tuple[int, int, float] | None:
    if not found.any():
        return None
    u = np.where(found, utility, -1.0)  # eq. 5.7: mu = -1 where no cell in the grid fits
    i = int(np.argmax(u))
    return int(rows[i]), int(cols[i]), float(u[i])


def fallback_circle(
    maps: PlanningMaps, masks: tuple[np.ndarray, np.ndarray], start: tuple[int, int],
    cfg: TargetConfig,
) -> tuple[int, int, float] | None:
    """Fig. 5.11 fallback: cells at ``fallback_radius_m`` (one per degree, visited allowed),
    reachable in a straight unblocked line; the farthest from obstacles wins."""
    blocked_cell = masks[0]
    n = max(1, round(cfg.fallback_radius_m / maps.geometry.resolution_m))
    rows, cols, inside = ray_cells(maps.table, maps.geometry, start, np.arange(360))
    if rows.shape[1] <= n:  # every ray leaves the grid before reaching the circle
        return None
    rows, cols, inside = rows[:, : n + 1], cols[:, : n + 1], inside[:, : n + 1]
    clear = ~path_blocked(maps, blocked_cell, rows, cols, inside, cfg.path_clearance_m,
                          cfg.path_unknown_clearance_m).any(axis=1)
    r, c = rows[:, n], cols[:, n]
    ok = clear & (maps.dist_obj_m[r, c] >= cfg.safety_distance_m) & ~maps.obstacle[r, c]
    ok &= ~maps.no_explore[r, c]
    ok &= maps.dist_unk_m[r, c] >= min(cfg.unknown_clearance_m, maps.dist_unk_m[start])
    if cfg.require_known_free:
        ok &= maps.known_free[r, c] | maps.visited[r, c]
    return _best(ok, r, c, maps.dist_obj_m[r, c])


def choose_target(maps: PlanningMaps, pose: DronePose, cfg: TargetConfig) -> TargetChoice:
    """§5.3.1 order: FOV set (forward_UF), forward set (forward_UF), rear set (backward_UF),
    fixed circle; NONE if even the circle has no safe cell."""
    start = maps.geometry.cell_of(pose.x, pose.y)
    if not maps.geometry.inside(*start):
        return TargetChoice(TargetKind.NONE)
    masks = cell_masks(maps, cfg)
    half_fov, half_fwd = cfg.fov_sector_deg / 2.0, cfg.forward_sector_deg / 2.0
    sectors = (
        (TargetKind.FOV, -1.0, half_fov),
        (TargetKind.FORWARD, half_fov, half_fwd),
        (TargetKind.BACKWARD, half_fwd, 180.0),
    )
    for kind, lo, hi in sectors:
        offsets = sector_offsets_deg(lo, hi)
        if len(offsets) == 0:
            continue
        found, rows, cols = first_fitting_cells(
            maps, masks, start, ray_directions(pose.yaw_deg, offsets), cfg.path_clearance_m,
            cfg.path_unknown_clearance_m)
        d_obj, d_unk = maps.dist_obj_m[rows, cols], maps.dist_unk_m[rows, cols]
        u = backward_utility(d_obj) if kind is TargetKind.BACKWARD else forward_utility(
            d_obj, d_unk, cfg)
        best = _best(found, rows, cols, u)
        if best is not None:
            return TargetChoice(kind, *best)
    best = fallback_circle(maps, masks, start, cfg)
    return TargetChoice(TargetKind.FALLBACK, *best) if best else TargetChoice(TargetKind.NONE)


def grid_diagonal_m(geo: GridGeometry) -> float:
    return math.hypot(geo.width, geo.height) * geo.resolution_m


def planning_maps(
    geometry: GridGeometry,
    obstacle: np.ndarray,
    unknown: np.ndarray,
    visited: np.ndarray | None = None,
    no_explore: np.ndarray | None = None,
) -> PlanningMaps:
    """Build a snapshot from plain layers (exact EDT distances): for tools, replays, tests."""
    obstacle = np.asarray(obstacle, dtype=bool)
    unknown = np.asarray(unknown, dtype=bool) & ~obstacle
    empty = np.zeros(geometry.shape, dtype=bool)
    cap = grid_diagonal_m(geometry)
    r = geometry.resolution_m
    return PlanningMaps(
        geometry, table_for(geometry), obstacle, ~unknown & ~obstacle,
        empty if visited is None else np.asarray(visited, dtype=bool),
        empty if no_explore is None else np.asarray(no_explore, dtype=bool),
        np.minimum(edt_fast(obstacle) * r, cap), np.minimum(edt_fast(unknown) * r, cap),
    )
