"""Nearest-frontier baseline (Yamauchi): regions, size filter, nearest by path."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.explore.config import ExploreConfig, FrontierConfig
from monoexplore.explore.decision import DecisionKind, decide_frontier
from monoexplore.explore.frontier import frontier_cells, frontier_regions, nearest_frontier
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.orientation import angle_diff_deg
from monoexplore.explore.targets import planning_maps

GEO = GridGeometry(80, 80, 0.1, (0.0, 0.0))
CFG = FrontierConfig(clearance_m=0.3)


def test_frontier_cells_and_size_filter() -> None:
    unknown = np.zeros((20, 20), dtype=bool)
    unknown[:, 15:] = True  # a long frontier at col 14
    unknown[2, 2] = True  # a tiny hole: its 8 neighbours are one small region
    known = ~unknown
    front = frontier_cells(known, unknown)
    assert front[:, 14].all() and front[1:4, 1:4].sum() == 8 and front.sum() == 28
    labels, n = frontier_regions(front, min_cells=10)
    assert n == 1 and (labels[:, 14] == 1).all() and labels[1:4, 1:4].max() == 0


def _wall_scene() -> tuple[np.ndarray, np.ndarray, DronePose]:
    obstacle = np.zeros(GEO.shape, dtype=bool)
    obstacle[20, 10:71] = True  # a wall at y = 2 m from x = 1 m to 7 m
    unknown = np.zeros(GEO.shape, dtype=bool)
    unknown[25:36, 35:46] = True  # A: just behind the wall, 1.5 m from the drone in a line
    return obstacle, unknown, DronePose(4.05, 1.05, 1.0, 0.0)


def _check_path(plan, obstacle, clearance_m) -> None:
    cells = plan.path_cells
    assert (np.abs(np.diff(cells, axis=0)) <= 1).all()  # 8-connected
    fr, fc = np.nonzero(obstacle)
    for r, c in cells[1:]:
        assert np.hypot(fr - r, fc - c).min() * 0.1 >= clearance_m - 1e-9


def test_goes_around_the_obstacle_to_the_only_frontier() -> None:
    obstacle, unknown, pose = _wall_scene()
    maps = planning_maps(GEO, obstacle, unknown)
    plan = nearest_frontier(maps, unknown, GEO.cell_of(pose.x, pose.y), CFG)
    assert plan is not None and 24 <= plan.row <= 36 and 34 <= plan.col <= 46
    assert plan.path_length_m > 6.0  # around an end of the 6 m wall, not through it
    _check_path(plan, obstacle, CFG.clearance_m)


def test_nearest_by_path_not_by_straight_line() -> None:
    obstacle, unknown, pose = _wall_scene()
    unknown[5:16, 76:] = True  # B: 3.5 m away in a line, but nothing in between
    maps = planning_maps(GEO, obstacle, unknown)
    plan = nearest_frontier(maps, unknown, GEO.cell_of(pose.x, pose.y), CFG)
    assert plan is not None and plan.col >= 74 and 4 <= plan.row <= 16
    assert plan.path_length_m < 4.0
    assert angle_diff_deg(plan.look_deg, 0.0) <= 45.0  # looks into B, towards +x
    d = decide_frontier(maps, unknown, pose, ExploreConfig(frontier=CFG))
    assert d.kind is DecisionKind.FRONTIER and d.path_xy.shape[1] == 2
    assert math.isclose(d.path_xy[-1, 0], d.x) and math.isclose(d.path_xy[-1, 1], d.y)


def test_unreachable_frontiers_mean_hover() -> None:
    obstacle = np.zeros(GEO.shape, dtype=bool)
    obstacle[20, :] = True  # wall across the whole grid
    unknown = np.zeros(GEO.shape, dtype=bool)
    unknown[40:, :] = True  # frontier only beyond the wall
    maps = planning_maps(GEO, obstacle, unknown)
    pose = DronePose(4.05, 1.05, 1.0, 0.0)
    assert nearest_frontier(maps, unknown, GEO.cell_of(pose.x, pose.y), CFG) is None
    d = decide_frontier(maps, unknown, pose, ExploreConfig(frontier=CFG))
    assert d.kind is DecisionKind.NONE and not d.is_action


@given(st.integers(0, 2**32 - 1), st.integers(20, 60), st.integers(20, 60))
def test_property_frontier_targets_keep_the_clearance(seed: int, w: int, h: int) -> None:
    rng = np.random.default_rng(seed)
    geo = GridGeometry(w, h, 0.1, (0.0, 0.0))
    obstacle = rng.random(geo.shape) < 0.01
    unknown = rng.random(geo.shape) < 0.3
    maps = planning_maps(geo, obstacle, unknown)
    cfg = FrontierConfig()
    start = (int(rng.integers(0, h)), int(rng.integers(0, w)))
    plan = nearest_frontier(maps, unknown & ~obstacle, start, cfg)
    if plan is None:
        return
    assert geo.inside(plan.row, plan.col) and not obstacle[plan.row, plan.col]
    fr, fc = np.nonzero(obstacle)
    if len(fr):
        assert np.hypot(fr - plan.row, fc - plan.col).min() * 0.1 >= cfg.clearance_m - 1e-9
    assert tuple(plan.path_cells[0]) == start
    assert tuple(plan.path_cells[-1]) == (plan.row, plan.col)
