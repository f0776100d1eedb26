"""The run's map picture (like thesis Fig. 5.16) and coverage-over-time plots.

Everything is drawn in the ``map`` frame: the estimated grid as it is, the true floor plan
moved there through the true take-off pose (walls orange, solid when textured and dashed when
plain; obstacles in the flight slice as yellow shapes, lower ones dotted grey). Matplotlib's
object API only (``Figure``, no pyplot): thread-safe and headless. Files are written
atomically.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

from monoexplore.eval.metrics import (
    EvaluationError,
    GridMetrics,
    MetricsConfig,
    estimated_free,
    estimated_occupied,
    grid_values,
)
from monoexplore.eval.report import atomic_write
from monoexplore.messages import OccupancyGrid
from monoexplore.world.floorplan import apply_transform, world_to_map_transform
from monoexplore.world.geometry import footprint_polygon
from monoexplore.world.room import CylinderObstacle, Room

UNKNOWN_RGB = (0.80, 0.80, 0.80)
FREE_RGB = (0.98, 0.98, 0.96)
OCCUPIED_RGB = (0.50, 0.05, 0.05)
VISITED_RGBA = (0.35, 0.60, 0.95, 0.35)
WALL_COLOUR = "tab:orange"
OBSTACLE_COLOUR = "gold"
COLLISION_COLOUR = "red"


def grid_rgba(grid: OccupancyGrid, cfg: MetricsConfig) -> np.ndarray:
    """(H, W, 4) image of the estimate: unknown grey, free light, occupied dark red."""
    v = grid_values(grid)
    rgba = np.ones((*v.shape, 4))
    rgba[..., :3] = UNKNOWN_RGB
    rgba[estimated_free(v, cfg), :3] = FREE_RGB
    rgba[estimated_occupied(v, cfg), :3] = OCCUPIED_RGB
    return rgba


def grid_extent(grid: OccupancyGrid) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) of the grid in its frame, for ``imshow(origin="lower")``."""
    ox, oy = grid.origin_xy
    r = grid.resolution_m
    return (ox, ox + grid.width * r, oy, oy + grid.height * r)


def draw_grid(ax: Axes, grid: OccupancyGrid, cfg: MetricsConfig) -> None:
    ax.imshow(grid_rgba(grid, cfg), origin="lower", extent=grid_extent(grid),
              interpolation="nearest", zorder=0)  # fmt: skip


def draw_visited(ax: Axes, visited: OccupancyGrid) -> None:
    """Cells of the visited grid with a value > 0, as a translucent blue layer."""
    v = grid_values(visited) > 0
    rgba = np.zeros((*v.shape, 4))
    rgba[v] = VISITED_RGBA
    ax.imshow(rgba, origin="lower", extent=grid_extent(visited), interpolation="nearest",
              zorder=1)  # fmt: skip


def draw_floorplan_map(ax: Axes, room: Room, T_map_world: np.ndarray, z_min_m: float) -> None:
    """The true floor plan in the map frame: walls, then obstacle footprints (vector shapes)."""
    outline = apply_transform(T_map_world, np.asarray(room.outline, dtype=float))
    for i in range(room.n_edges):
        a, b = outline[i], outline[(i + 1) % room.n_edges]
        style = "-" if room.edge_texture(i).has_features else "--"
        ax.plot([a[0], b[0]], [a[1], b[1]], style, color=WALL_COLOUR, lw=2.5, zorder=3)
    for o in room.obstacles:
        in_slice = o.height > z_min_m
        kw = {"fill": in_slice, "facecolor": (1.0, 0.84, 0.0, 0.30), "zorder": 3,
              "edgecolor": OBSTACLE_COLOUR if in_slice else "0.45",
              "lw": 1.8 if in_slice else 1.0, "ls": "-" if in_slice else ":"}  # fmt: skip
        if isinstance(o, CylinderObstacle):
            c = apply_transform(T_map_world, np.asarray([o.center], dtype=float))[0]
            ax.add_patch(Circle(tuple(c), o.radius, **kw))
        else:
            ax.add_patch(Polygon(apply_transform(T_map_world, footprint_polygon(o)), **kw))


def _xy(a: object, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float).reshape(-1, 2) if np.size(a) else np.zeros((0, 2))
    if not np.isfinite(arr).all():
        raise EvaluationError(f"{name} has non-finite values")
    return arr


def metrics_line(m: GridMetrics) -> str:
    def pct(v: float | None) -> str:
        return "–" if v is None else f"{100 * v:.0f}%"

    return (f"coverage {pct(m.coverage)} · free precision {pct(m.free_precision)} · "
            f"occupied precision {pct(m.occupied_precision)} · "
            f"occupied recall {pct(m.occupied_recall)}")  # fmt: skip


def figure_title(title: str, metrics: GridMetrics | None, ablation: str | None) -> str:
    """The title, the metrics line, and an unmissable ablation label when there is one."""
    head = f"[ABLATION: {ablation}] {title}" if ablation else title
    return head if metrics is None else f"{head}\n{metrics_line(metrics)}"


def draw_collisions(ax: Axes, xy: np.ndarray) -> None:
    """A red X at each collision's true position, labelled with its index in the report's
    ``collision_events``."""
    for i, (x, y) in enumerate(xy):
        ax.plot(x, y, "X", color=COLLISION_COLOUR, ms=12, mec="k", mew=0.8, zorder=7)
        ax.annotate(str(i), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=9,
                    color=COLLISION_COLOUR, fontweight="bold", zorder=7)  # fmt: skip


def _collision_handle(n: int) -> Line2D:
    label = f"collision ({n}; number = index in collision_events)" if n else "collisions: none"
    return Line2D([], [], color=COLLISION_COLOUR, marker="X", mec="k", mew=0.8, ls="",
                  ms=10, label=label)  # fmt: skip


def _legend_handles(has_visited: bool, has_est: bool, has_targets: bool) -> list:
    h = [
        Patch(color=UNKNOWN_RGB, label="unknown"),
        Patch(color=FREE_RGB, ec="0.6", label="estimated free"),
        Patch(color=OCCUPIED_RGB, label="estimated occupied"),
        Line2D([], [], color=WALL_COLOUR, lw=2.5, label="true wall (textured)"),
        Line2D([], [], color=WALL_COLOUR, lw=2.5, ls="--", label="true wall (plain)"),
        Patch(fc=(1.0, 0.84, 0.0, 0.3), ec=OBSTACLE_COLOUR, label="true obstacle"),
        Line2D([], [], color="tab:blue", lw=1.6, label="flown path"),
        Line2D([], [], color="tab:green", marker="^", ls="", ms=9, label="take-off"),
    ]
    if has_visited:
        h.insert(3, Patch(color=VISITED_RGBA, label="visited"))
    if has_est:
        h.append(Line2D([], [], color="tab:purple", lw=1.2, ls="--", label="estimated path"))
    if has_targets:
        h.append(Line2D([], [], color="magenta", marker="x", ls="", label="targets"))
    return h


def _view_limits(ax: Axes, room: Room | None, T: np.ndarray, paths: list[np.ndarray],
                 grid: OccupancyGrid | None = None) -> None:
    """The room's outline and the paths in view; without a room, the map's known cells."""
    parts = list(paths)
    if room is not None:
        parts.append(apply_transform(T, np.asarray(room.outline, dtype=float)))
    elif grid is not None:
        known = np.flatnonzero(np.asarray(grid.data) >= 0)
        if known.size:
            iy, ix = np.divmod(known, grid.width)
            parts.append(np.column_stack([grid.origin_xy[0] + (ix + 0.5) * grid.resolution_m,
                                          grid.origin_xy[1] + (iy + 0.5) * grid.resolution_m]))
    parts = [q for q in parts if len(q)] or [np.zeros((1, 2))]
    pts = np.vstack(parts)
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def save_figure(fig: Figure, out_png: str | Path, dpi: int = 110) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return atomic_write(out_png, buf.getvalue())


def save_map_figure(
    room: Room | None,
    grid: OccupancyGrid,
    path_xy_map: np.ndarray,
    takeoff_xy: tuple[float, float],
    takeoff_yaw: float,
    out_png: str | Path,
    title: str,
    visited: OccupancyGrid | None = None,
    targets: np.ndarray | None = None,
    *,
    estimated_path_xy_map: np.ndarray | None = None,
    metrics: GridMetrics | None = None,
    ablation: str | None = None,
    config: MetricsConfig | None = None,
    collisions_xy_map: np.ndarray | None = None,
) -> Path:
    """The estimated map (unknown / free / occupied, optional visited layer) with the true floor
    plan, the flown path, the take-off and the targets over it, all in the map frame (thesis
    Fig. 5.16). ``metrics`` go into the title, ``ablation`` in front of it.
    ``collisions_xy_map`` (true positions, in report order): a numbered red X each, and a
    legend entry (``collisions: none`` for an empty array; no entry for ``None``)."""
    cfg = config or MetricsConfig()
    T = world_to_map_transform(tuple(takeoff_xy), float(takeoff_yaw))
    path = _xy(path_xy_map, "path_xy_map")
    est = None if estimated_path_xy_map is None else _xy(estimated_path_xy_map, "estimated path")
    tgt = None if targets is None else _xy(targets, "targets")
    hits = None if collisions_xy_map is None else _xy(collisions_xy_map, "collisions_xy_map")
    fig = Figure(figsize=(10, 7))
    ax = fig.add_subplot()
    ax.set_facecolor(UNKNOWN_RGB)  # beyond the grid nothing is known either
    draw_grid(ax, grid, cfg)
    if visited is not None:
        draw_visited(ax, visited)
    if room is not None:  # a hardware flight without a room file: the map alone
        draw_floorplan_map(ax, room, T, cfg.z_min_m)
    if len(path):
        ax.plot(path[:, 0], path[:, 1], "-", color="tab:blue", lw=1.6, zorder=4)
    if est is not None and len(est):
        ax.plot(est[:, 0], est[:, 1], "--", color="tab:purple", lw=1.2, zorder=4)
    if tgt is not None and len(tgt):
        ax.plot(tgt[:, 0], tgt[:, 1], "x", color="magenta", ms=7, mew=2, zorder=5)
    if hits is not None:
        draw_collisions(ax, hits)
    ax.plot(0.0, 0.0, "^", color="tab:green", ms=11, mec="k", zorder=6)
    ax.annotate("", xy=(0.6, 0.0), xytext=(0.0, 0.0), zorder=6,
                arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 2})  # fmt: skip
    _view_limits(ax, room, T, [path] + ([est] if est is not None else []), grid)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (map: take-off heading)")
    ax.set_ylabel("y [m] (map)")
    ax.set_title(figure_title(title, metrics, ablation), fontsize=10)
    handles = _legend_handles(visited is not None, est is not None, tgt is not None)
    if hits is not None:
        handles.append(_collision_handle(len(hits)))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out_png)


def save_coverage_plot(
    curves: Mapping[str, Sequence[Sequence[float]]],
    out_png: str | Path,
    title: str = "Coverage over time",
    ablation: str | None = None,
) -> Path:
    """Coverage (%) against flight time (s), one line per label (e.g. room / strategy / seed)."""
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    for label, curve in curves.items():
        c = np.asarray(curve, dtype=float).reshape(-1, 2)
        if not np.isfinite(c).all():
            raise EvaluationError(f"coverage curve {label!r} has non-finite values")
        ax.plot(c[:, 0], 100 * c[:, 1], "-", marker="." if len(c) < 60 else None, label=label)
    ax.set_xlabel("flight time [s]")
    ax.set_ylabel("coverage [%] (DESIGN §5)")
    ax.set_ylim(0, 100 * (1 + 0.02))
    ax.set_xlim(left=0)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"[ABLATION: {ablation}] {title}" if ablation else title)
    if curves:
        ax.legend(fontsize=8, loc="lower right", ncol=max(1, math.ceil(len(curves) / 12)))
    fig.tight_layout()
    return save_figure(fig, out_png)


__all__ = [
    "draw_collisions",
    "draw_floorplan_map",
    "figure_title",
    "save_coverage_plot",
    "save_map_figure",
]
