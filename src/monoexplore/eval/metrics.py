"""Evaluation metrics from ground truth (DESIGN.md §5), computed after the fact, never fed back.

The evaluation grid is the estimated grid's lattice (same resolution, cell corners on the same
lines) in the ``map`` frame, extended to cover the whole room: the true floor plan is
rasterized from the room file through the true take-off pose (``world_to_map_transform``), so
a true cell and an estimated cell with the same index are the same square of the room.

Estimated cells are read from the ``nav_msgs/OccupancyGrid`` values like the exploration
manager does (obstacle when the eq. 5.3 probability exceeds 1/3): *occupied* if
``v > occupied_threshold`` (33), *free* if ``0 <= v <= free_threshold`` (33); ``-1`` is
unknown. Distances between cells are between cell centres (SciPy's exact Euclidean distance
transform); connectivity for "reachable from the start" is 8-neighbour by default.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.messages import OccupancyGrid
from monoexplore.world import HULL_RADIUS_M
from monoexplore.world import geometry as geo
from monoexplore.world.floorplan import (
    FloorPlan,
    apply_transform,
    rasterize_room,
    world_to_map_transform,
)
from monoexplore.world.room import Room


class EvaluationError(MonoexploreError, ValueError):
    """Evaluation input is inconsistent (grid malformed, trajectories of different lengths...)."""


@dataclass(frozen=True)
class MetricsConfig:
    """How estimated cells are classified and compared with the truth (DESIGN §5)."""

    free_threshold: int = 33  # estimated free: 0 <= v <= this (explore: obstacle iff p > 1/3)
    occupied_threshold: int = 33  # estimated occupied: v > this
    surface_tolerance_m: float = 0.15  # DESIGN §5: "within 0.15 m of a true surface"
    hull_radius_m: float = HULL_RADIUS_M  # DESIGN §6: collision radius 0.26 m
    connectivity: int = 8  # 8 (diagonal moves) or 4 neighbours for reachability
    z_min_m: float = 0.2  # DESIGN §5 flight slice
    z_max_m: float = 2.1

    def __post_init__(self) -> None:
        if not 0 <= self.free_threshold <= self.occupied_threshold < 100:
            raise ConfigError(
                "metrics: need 0 <= free_threshold <= occupied_threshold < 100, got "
                f"{self.free_threshold}, {self.occupied_threshold}"
            )
        for name in ("surface_tolerance_m", "hull_radius_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"metrics.{name} must be a finite number >= 0, got {v!r}")
        if self.connectivity not in (4, 8):
            raise ConfigError(f"metrics.connectivity must be 4 or 8, got {self.connectivity!r}")
        if not 0 <= self.z_min_m < self.z_max_m:
            raise ConfigError("metrics: need 0 <= z_min_m < z_max_m")


@dataclass(frozen=True)
class GridMetrics:
    """DESIGN §5 metrics of one estimated grid; a ratio is ``None`` when its denominator is 0
    (the quantity does not exist, e.g. no estimated occupied cell)."""

    coverage: float
    free_precision: float | None
    occupied_precision: float | None
    occupied_recall: float | None
    explorable_cells: int
    estimated_free_cells: int
    estimated_occupied_cells: int
    textured_surface_cells: int
    resolution_m: float


# --- the estimated grid ----------------------------------------------------------------------
def grid_values(grid: OccupancyGrid) -> np.ndarray:
    """The grid's values as an (H, W) int16 array, checked: size, range, resolution."""
    if not (math.isfinite(grid.resolution_m) and grid.resolution_m > 0):
        raise EvaluationError(f"occupancy grid resolution_m must be > 0, got {grid.resolution_m}")
    if grid.width < 1 or grid.height < 1:
        raise EvaluationError(f"occupancy grid is empty ({grid.width} x {grid.height})")
    data = np.asarray(grid.data)
    if data.size != grid.width * grid.height:
        raise EvaluationError(
            f"occupancy grid data has {data.size} values, width x height = "
            f"{grid.width} x {grid.height} = {grid.width * grid.height}"
        )
    values = data.astype(np.int16).reshape(grid.height, grid.width)
    if values.min() < -1 or values.max() > 100:
        raise EvaluationError("occupancy grid values must be -1 (unknown) or 0-100")
    return values


def estimated_free(values: np.ndarray, cfg: MetricsConfig) -> np.ndarray:
    """Known cells whose occupancy is at most ``free_threshold``."""
    return (values >= 0) & (values <= cfg.free_threshold)


def estimated_occupied(values: np.ndarray, cfg: MetricsConfig) -> np.ndarray:
    """Cells whose occupancy exceeds ``occupied_threshold`` (the explore obstacle rule)."""
    return values > cfg.occupied_threshold


# --- the true floor plan on the estimated lattice ---------------------------------------------
def evaluation_lattice(
    room: Room, grid: OccupancyGrid, T_map_world: np.ndarray
) -> tuple[tuple[float, float], tuple[int, int], tuple[int, int]]:
    """(origin_xy, shape, (row, col) of the estimated grid's cell (0, 0)) of the evaluation
    lattice: the estimated grid's cells, extended by whole cells to cover the room's outline
    (map frame) with one spare cell on every side."""
    res, o = grid.resolution_m, np.asarray(grid.origin_xy, dtype=float)
    corners = apply_transform(T_map_world, np.asarray(room.outline, dtype=float))
    lo = np.minimum(np.floor((corners.min(axis=0) - o) / res) - 1, 0).astype(int)  # (col, row)
    size = np.array([grid.width, grid.height])
    hi = np.maximum(np.ceil((corners.max(axis=0) - o) / res) + 1, size).astype(int)
    origin = o + lo * res
    shape = (int(hi[1] - lo[1]), int(hi[0] - lo[0]))
    return (float(origin[0]), float(origin[1])), shape, (int(-lo[1]), int(-lo[0]))


def embed(values: np.ndarray, shape: tuple[int, int], offset: tuple[int, int]) -> np.ndarray:
    """``values`` placed at ``offset`` (row, col) in an array of ``shape`` filled with -1."""
    out = np.full(shape, -1, dtype=values.dtype)
    r, c = offset
    out[r : r + values.shape[0], c : c + values.shape[1]] = values
    return out


def exact_clearance(room: Room, plan: FloorPlan) -> np.ndarray:
    """Exact 2-D distance (H, W) from each true free cell centre to the nearest wall line or
    footprint of an obstacle in the flight slice; 0 on cells that are not free."""
    free = plan.free
    pts = plan.cell_centers_world()[free]
    a, b = geo.polygon_edges(room.outline)
    best = np.min(geo.distance_to_segments(pts, a, b), axis=1)
    for o in room.obstacles:
        if o.height > plan.z_min_m:
            best = np.minimum(best, geo.footprint_distance(o, pts))
    out = np.zeros(plan.shape)
    out[free] = best
    return out


def edt_clearance(plan: FloorPlan) -> np.ndarray:
    """Raster clearance (H, W): distance from each free cell centre to the nearest non-free
    cell centre (beyond the plan counts as not free) minus half a cell: exact for a wall on grid
    lines, otherwise up to half a cell short; 0 off free space."""
    free = np.pad(plan.free, 1)  # beyond the plan is not free space either
    d = ndimage.distance_transform_edt(free, sampling=plan.resolution_m)[1:-1, 1:-1]
    return np.where(plan.free, np.maximum(d - plan.resolution_m / 2, 0.0), 0.0)


def distance_to_mask_m(mask: np.ndarray, resolution_m: float) -> np.ndarray:
    """Distance (H, W) from every cell centre to the nearest True cell centre; inf if none."""
    if not mask.any():
        return np.full(mask.shape, np.inf)
    return ndimage.distance_transform_edt(~mask, sampling=resolution_m)


def explorable_cells(
    plan: FloorPlan,
    start_xy_map: tuple[float, float],
    hull_radius_m: float = HULL_RADIUS_M,
    *,
    clearance_m: np.ndarray | None = None,
    connectivity: int = 8,
) -> np.ndarray:
    """DESIGN §5 explorable cells E (H, W) bool: true free cells inside the outline with
    clearance >= ``hull_radius_m``, in the ``connectivity``-connected components that hold the
    start. ``clearance_m`` defaults to :func:`edt_clearance`; pass :func:`exact_clearance` when
    the room is at hand. The start seeds every such cell within one cell diagonal of it (its
    own cell centre may sit a little closer to a wall than the start itself)."""
    if connectivity not in (4, 8):
        raise EvaluationError(f"connectivity must be 4 or 8, got {connectivity!r}")
    clear = edt_clearance(plan) if clearance_m is None else np.asarray(clearance_m)
    if clear.shape != plan.shape:
        raise EvaluationError(f"clearance_m has shape {clear.shape}, the plan {plan.shape}")
    ok = plan.free & (clear >= hull_radius_m - 1e-9)
    structure = ndimage.generate_binary_structure(2, 2 if connectivity == 8 else 1)
    labels, _ = ndimage.label(ok, structure=structure)
    centres = plan.cell_centers()
    near = np.hypot(*(centres - np.asarray(start_xy_map, dtype=float)).transpose(2, 0, 1))
    seeds = np.unique(labels[ok & (near <= plan.resolution_m * math.sqrt(2) + 1e-9)])
    if seeds.size == 0:
        raise EvaluationError(
            f"no explorable cell within one cell of the start {tuple(start_xy_map)} (map frame): "
            "is the take-off pose right, and is the start >= the hull radius from every wall?"
        )
    return np.isin(labels, seeds)


@dataclass(frozen=True, eq=False)
class Truth:
    """The truth layers an estimated grid is scored against (evaluation lattice, map frame)."""

    plan: FloorPlan
    explorable: np.ndarray
    surface_or_solid: np.ndarray  # wall/footprint boundary cells and in-slice footprints
    offset: tuple[int, int]  # (row, col) of the estimated grid's cell (0, 0)


def ratio(num: int, den: int) -> float | None:
    return float(num) / den if den else None


class GridEvaluator:
    """Scores estimated grids of one run against the room; the truth is rasterized once per
    grid geometry (resolution, origin, size) and cached, so a coverage curve is cheap."""

    def __init__(
        self,
        room: Room,
        takeoff_xy: tuple[float, float],
        takeoff_yaw: float,
        config: MetricsConfig | None = None,
    ) -> None:
        self.room = room
        self.config = config or MetricsConfig()
        self.T_map_world = world_to_map_transform(tuple(takeoff_xy), float(takeoff_yaw))
        self._key: tuple | None = None
        self._truth: Truth | None = None

    def truth(self, grid: OccupancyGrid) -> Truth:
        key = (grid.resolution_m, tuple(grid.origin_xy), grid.width, grid.height)
        if key != self._key or self._truth is None:
            self._truth, self._key = self._rasterize(grid), key
        return self._truth

    def _rasterize(self, grid: OccupancyGrid) -> Truth:
        cfg = self.config
        origin, shape, offset = evaluation_lattice(self.room, grid, self.T_map_world)
        plan = rasterize_room(
            self.room, grid.resolution_m, cfg.z_min_m, cfg.z_max_m,
            transform=self.T_map_world, origin_xy=origin, shape=shape, frame_id="map",
        )  # fmt: skip
        clear = exact_clearance(self.room, plan)
        E = explorable_cells(plan, (0.0, 0.0), cfg.hull_radius_m, clearance_m=clear,
                             connectivity=cfg.connectivity)  # fmt: skip
        solid = plan.surface | (plan.occupied & plan.inside)
        return Truth(plan, E, solid, offset)

    def __call__(self, grid: OccupancyGrid) -> GridMetrics:
        """DESIGN §5: coverage, free precision, occupied precision and recall."""
        values = grid_values(grid)
        t, cfg = self.truth(grid), self.config
        values = embed(values, t.plan.shape, t.offset)
        free, occ = estimated_free(values, cfg), estimated_occupied(values, cfg)
        res, tol = t.plan.resolution_m, cfg.surface_tolerance_m + 1e-9
        near_truth = distance_to_mask_m(t.surface_or_solid, res) <= tol
        near_estimate = distance_to_mask_m(occ, res) <= tol
        textured = t.plan.textured_surface
        n_e = int(t.explorable.sum())
        return GridMetrics(
            coverage=float((t.explorable & free).sum()) / n_e,
            free_precision=ratio(int((free & t.plan.free).sum()), int(free.sum())),
            occupied_precision=ratio(int((occ & near_truth).sum()), int(occ.sum())),
            occupied_recall=ratio(int((textured & near_estimate).sum()), int(textured.sum())),
            explorable_cells=n_e,
            estimated_free_cells=int(free.sum()),
            estimated_occupied_cells=int(occ.sum()),
            textured_surface_cells=int(textured.sum()),
            resolution_m=res,
        )


def grid_metrics(
    estimated: OccupancyGrid,
    room: Room,
    takeoff_xy: tuple[float, float],
    takeoff_yaw: float,
    config: MetricsConfig | None = None,
) -> GridMetrics:
    """DESIGN §5 metrics of one estimated grid (map frame) against the room (world frame),
    related by the true take-off pose."""
    return GridEvaluator(room, takeoff_xy, takeoff_yaw, config)(estimated)


def coverage_curve(
    stamped_grids: Iterable[tuple[float, OccupancyGrid]], evaluator: GridEvaluator
) -> list[tuple[float, float]]:
    """``[(flight_time_s, coverage)]`` of a run's grid snapshots (DESIGN §4 coverage_curve)."""
    return [(float(t), evaluator(g).coverage) for t, g in stamped_grids]


def max_curve_gap_s(curve: Sequence[Sequence[float]], flight_time_s: float) -> float:
    """Largest time without a coverage point over [0, flight_time_s] (DESIGN §4 asks <= 10 s)."""
    ts = [0.0, *(float(p[0]) for p in curve), float(flight_time_s)]
    return max(b - a for a, b in itertools.pairwise(ts)) if curve else flight_time_s


# --- trajectories -------------------------------------------------------------------------------
def _xyz(a: object, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise EvaluationError(f"{name} must have shape (N, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise EvaluationError(f"{name} has non-finite values")
    return arr


def world_to_map_xyz(
    xyz_world: np.ndarray, takeoff_xy: tuple[float, float], takeoff_yaw: float
) -> np.ndarray:
    """World points (N, 3) in the map frame (DESIGN §1: origin at the take-off position on the
    floor, x along the take-off yaw); z is unchanged (both frames have z = 0 on the floor)."""
    p = _xyz(xyz_world, "xyz_world")
    T = world_to_map_transform(tuple(takeoff_xy), float(takeoff_yaw))
    return np.column_stack([apply_transform(T, p[:, :2]), p[:, 2]])


def ate_rmse_m(
    est_xyz_map: np.ndarray,
    true_xyz_world: np.ndarray,
    takeoff_xy: tuple[float, float],
    takeoff_yaw: float,
) -> float | None:
    """DESIGN §4 ``ate_rmse_m``: sqrt(mean |p_est - T_map_world p_true|^2) over paired samples,
    with nothing fitted: the only alignment is the known take-off pose. ``None`` if no pair."""
    est, true = _xyz(est_xyz_map, "est_xyz_map"), _xyz(true_xyz_world, "true_xyz_world")
    if est.shape != true.shape:
        raise EvaluationError(f"ATE needs paired samples, got {est.shape} and {true.shape}")
    if len(est) == 0:
        return None
    err = est - world_to_map_xyz(true, takeoff_xy, takeoff_yaw)
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def path_length_m(xyz: np.ndarray) -> float:
    """Sum of the segment lengths of a polyline (N, 3) (DESIGN §4 ``path_length_m``)."""
    p = _xyz(xyz, "xyz")
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def scale_error(estimated_scale: float | None, true_scale: float) -> float | None:
    """DESIGN §4 ``|estimated / true - 1|``; ``None`` when there is no estimate."""
    if estimated_scale is None:
        return None
    if not (math.isfinite(true_scale) and true_scale > 0):
        raise EvaluationError(f"true_scale must be a positive number, got {true_scale!r}")
    if not math.isfinite(estimated_scale):
        raise EvaluationError(f"estimated_scale must be finite, got {estimated_scale!r}")
    return abs(estimated_scale / true_scale - 1.0)


__all__ = [
    "EvaluationError",
    "GridEvaluator",
    "GridMetrics",
    "MetricsConfig",
    "Truth",
    "ate_rmse_m",
    "coverage_curve",
    "distance_to_mask_m",
    "edt_clearance",
    "estimated_free",
    "estimated_occupied",
    "exact_clearance",
    "explorable_cells",
    "grid_metrics",
    "grid_values",
    "max_curve_gap_s",
    "path_length_m",
    "scale_error",
    "world_to_map_xyz",
]
