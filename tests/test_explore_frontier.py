"""Nearest-frontier baseline (Yamauchi): regions, size filter, nearest by path."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.explore.config import ExploreConfig, FrontierConfig
from monoexplore.explore.decision import DecisionKind, decide_frontier
from monoexplore.explore.frontier import (
    FrontierPlan,
    frontier_cells,
    frontier_regions,
    line_of_sight,
    nearest_frontier,
)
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


def _wall_strip_scene() -> tuple[np.ndarray, np.ndarray, DronePose]:
    """A wall at row 60 with an unknown strip (rows 58-59) before it: every cell within
    0.8 m of the frontier (row 57) is within 1.2 m of the wall, so there is no near goal."""
    obstacle = np.zeros(GEO.shape, dtype=bool)
    obstacle[60, :] = True
    unknown = np.zeros(GEO.shape, dtype=bool)
    unknown[58:60, :] = True
    unknown[61:, :] = True
    return obstacle, unknown, DronePose(4.05, 1.05, 1.0, 0.0)


def test_a_frontier_along_a_wall_is_looked_at_from_afar() -> None:
    obstacle, unknown, pose = _wall_strip_scene()
    maps = planning_maps(GEO, obstacle, unknown)
    cfg = FrontierConfig()  # clearance 1.2 m, far views 2.4-3.4 m
    start = GEO.cell_of(pose.x, pose.y)
    assert nearest_frontier(maps, unknown, start, cfg, 0.5, 0.45) is None  # Yamauchi: none
    none = np.zeros(GEO.shape, dtype=bool)
    plan = nearest_frontier(maps, unknown, start, cfg, 0.5, 0.45, far_excluded=none)
    assert plan is not None and plan.far
    assert plan.row == 57 - 34  # the nearest cell 3.4 m from the frontier, straight ahead
    assert plan.front_cell[0] == 57 and angle_diff_deg(plan.look_deg, 90.0) <= 1.0
    excluded = np.zeros(GEO.shape, dtype=bool)
    excluded[57, :] = True  # every frontier cell looked at from afar often enough
    assert nearest_frontier(maps, unknown, start, cfg, 0.5, 0.45, excluded) is None


def test_a_far_look_needs_a_line_of_sight_across_proven_cells() -> None:
    obstacle, unknown, pose = _wall_strip_scene()
    unknown[25:40, :] = True  # an unknown band across the room between drone and frontier
    unknown[25:40, 78:] = False  # ... but for a passage at the east edge
    maps = planning_maps(GEO, obstacle, unknown)
    none = np.zeros(GEO.shape, dtype=bool)
    plan = nearest_frontier(maps, unknown, GEO.cell_of(pose.x, pose.y), FrontierConfig(),
                            0.5, 0.45, none)
    assert plan is None or plan.far is False or plan.row >= 40  # not from behind the band
    see = ~unknown & ~obstacle
    assert not line_of_sight(see, (20, 40), (57, 40))
    assert line_of_sight(see, (45, 40), (57, 40))


class _FarLooks:
    """The wall-strip scene and a far-look counter that does what the planner does."""

    def __init__(self) -> None:
        from monoexplore.explore.planner import far_look_cover

        self.cover = far_look_cover
        obstacle, self.unknown, self.pose = _wall_strip_scene()
        self.maps = planning_maps(GEO, obstacle, self.unknown)
        self.cfg = ExploreConfig()
        self.looks = np.zeros(GEO.shape, dtype=np.int16)
        self.told: list[FrontierPlan] = []

    def _count(self, plan: FrontierPlan) -> None:
        self.told.append(plan)
        self.looks += self.cover(GEO, plan, self.cfg)

    def decide(self):
        return decide_frontier(self.maps, self.unknown, self.pose, self.cfg,
                               self.looks >= self.cfg.frontier.max_far_looks, self._count)


def test_the_dynamic_fallback_counts_far_looks_per_place() -> None:
    f = _FarLooks()
    for _ in range(2):
        assert f.decide().kind is DecisionKind.FRONTIER
    told = f.told
    assert len(told) == 2 and told[0].front_cell == told[1].front_cell  # one place twice ...
    assert f.decide().kind is DecisionKind.FRONTIER and told[2].front_cell != told[0].front_cell
    # ... then a place the first two looks did not cover, from another cell
    assert not f.cover(GEO, told[0], f.cfg)[told[2].front_cell]
    assert (told[2].row, told[2].col) != (told[0].row, told[0].col)


def test_far_looks_from_one_cell_are_bounded() -> None:
    """The airlab regression of 2026-12-18: a long frontier strip was looked at place by
    place from the same cell. Looks from any one goal cell stay within max_far_looks."""
    from collections import Counter

    f = _FarLooks()
    for _ in range(30):
        if f.decide().kind is not DecisionKind.FRONTIER:
            break
    per_cell = Counter((p.row, p.col) for p in f.told)
    assert f.told and max(per_cell.values()) <= f.cfg.frontier.max_far_looks
    assert len(f.told) < 30  # the strip (8 m) runs out of uncovered places


def test_view_cone_exact_cells() -> None:
    from monoexplore.explore.frontier import view_cone

    cone = view_cone((11, 11), 5, 5, 0.0, 45.0, 3.0)  # heading +col, 90 deg wide, 3 cells
    assert cone[5, 5] and cone[5, 8] and cone[6, 6] and cone[4, 6] and cone[7, 7]
    assert not cone[5, 4] and not cone[7, 6] and not cone[5, 9] and not cone[8, 8]
    assert int(cone.sum()) == 1 + 3 + 5 + 1  # the cell, then columns +1, +2, +3
def test_after_a_far_look_the_planner_steps_sideways_at_the_heading() -> None:
    from monoexplore.explore.decision import decide_parallax

    obstacle, unknown, _ = _wall_strip_scene()
    maps = planning_maps(GEO, obstacle, unknown)
    cfg = ExploreConfig()
    looking = DronePose(4.05, 2.35, 1.0, math.pi / 2)  # at the far-look cell, facing the wall
    d = decide_parallax(maps, looking, cfg)
    assert d.kind is DecisionKind.PARALLAX
    assert math.isclose(d.x, 4.05 - 0.4, abs_tol=1e-9) and math.isclose(d.y, 2.35, abs_tol=1e-9)
    assert d.yaw_deg == 90  # the heading is kept: both frames see the same floor
    blocked = obstacle.copy()
    blocked[:, 36] = True  # a wall 0.4 m to the left (west): step right instead
    d = decide_parallax(planning_maps(GEO, blocked, unknown), looking, cfg)
    assert d.kind is DecisionKind.PARALLAX and math.isclose(d.x, 4.05 + 0.4, abs_tol=1e-9)
    blocked[:, 44] = True  # and to the right: no step, hover
    assert decide_parallax(planning_maps(GEO, blocked, unknown), looking, cfg).kind is (
        DecisionKind.NONE)


def test_the_planner_follows_a_far_look_with_its_parallax_step(monkeypatch) -> None:
    """The wiring: nothing for the FFC, a far look from the frontier fallback, then the
    sideways step, then planning as usual."""
    from monoexplore.explore import Planner
    from monoexplore.explore import planner as planner_module
    from monoexplore.explore.decision import hover

    monkeypatch.setattr(planner_module, "decide_dynamic", lambda maps, p, cfg: hover(p))
    pl = Planner(ExploreConfig())
    occ, geo = pl.occupancy, pl.occupancy.geometry
    r0, c0 = geo.cell_of(0.0, 0.0)
    occ.free[r0 - 40:r0 + 17, c0 - 40:c0 + 40] = True  # proven floor up to a strip ...
    occ._obstacle[r0 + 20, c0 - 40:c0 + 40] = True  # ... before a wall 2 m north
    occ.free &= ~occ._obstacle
    occ.version += 1
    pose = DronePose(0.05, -1.5, 1.0, 0.0)
    first = pl.plan(pose)
    assert first.kind is DecisionKind.FRONTIER  # a far look (north or south: both 2.5 m off)
    assert pl._parallax_due
    there = DronePose(first.x, first.y, 1.0, math.radians(first.yaw_deg))
    second = pl.plan(there)
    assert second.kind is DecisionKind.PARALLAX and second.yaw_deg == first.yaw_deg
    assert math.isclose(math.hypot(second.x - there.x, second.y - there.y), 0.4, abs_tol=1e-6)
    assert pl.plan(there).kind is not DecisionKind.PARALLAX  # one step per far look
