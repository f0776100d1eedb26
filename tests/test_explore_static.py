"""Static strategies (thesis §5.3, Fig. 5.7): each produces its pattern."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monoexplore.errors import ConfigError
from monoexplore.explore.config import ExploreConfig, StaticConfig, StrategyKind
from monoexplore.explore.grid import DronePose
from monoexplore.explore.planner import Planner
from monoexplore.explore.static_strategies import (
    StaticPlan,
    circle_path,
    double_half_star_path,
    square_path,
    star_path,
)
from monoexplore.messages import Direction, DroneState, Rotation

START = DronePose(1.0, 2.0, 1.0, math.radians(30.0))
CFG = StaticConfig(step_m=0.4)


def _deg(a: float) -> float:
    return math.degrees(a) % 360


def test_circle_is_a_closed_regular_octagon() -> None:
    wps = circle_path(START, CFG)
    assert len(wps) == 8
    xy = np.array([[START.x, START.y]] + [[w.x, w.y] for w in wps])
    np.testing.assert_allclose(np.linalg.norm(np.diff(xy, axis=0), axis=1), 0.4)
    np.testing.assert_allclose(xy[-1], xy[0], atol=1e-12)
    for k, w in enumerate(wps, start=1):
        assert _deg(w.yaw) == pytest.approx((30 + 45 * k) % 360)
        heading = math.atan2(xy[k, 1] - xy[k - 1, 1], xy[k, 0] - xy[k - 1, 0])
        assert math.isclose(math.cos(heading - w.yaw), 1.0)  # moves along the new heading
        assert w.direction is Direction.FORWARD and w.rot is Rotation.ANTICLOCKWISE


def test_star_returns_to_the_start_every_two_steps() -> None:
    wps = star_path(START, CFG)
    assert len(wps) == 16
    for k in range(8):
        out, back = wps[2 * k], wps[2 * k + 1]
        assert _deg(out.yaw) == pytest.approx((30 - 45 * (k + 1)) % 360)
        assert math.hypot(out.x - START.x, out.y - START.y) == pytest.approx(0.4)
        assert (back.x, back.y) == (START.x, START.y) and back.yaw == out.yaw
        assert out.direction is Direction.FORWARD and back.direction is Direction.BACKWARD
        assert out.rot is Rotation.CLOCKWISE


def test_double_half_star_turns_left_then_right() -> None:
    wps = double_half_star_path(START, CFG)
    assert len(wps) == 16
    outs = wps[0::2]
    assert [round(_deg(w.yaw)) for w in outs] == [75, 120, 165, 210, 345, 300, 255, 210]
    assert [w.rot for w in outs] == [Rotation.ANTICLOCKWISE] * 4 + [Rotation.CLOCKWISE] * 4
    assert all((w.x, w.y) == (START.x, START.y) for w in wps[1::2])


def test_static_plan_steps_and_finishes() -> None:
    plan = StaticPlan(StrategyKind.STAR, START, CFG)
    got = [plan.next() for _ in range(17)]
    assert got[-1] is None and all(g is not None for g in got[:-1])
    with pytest.raises(ConfigError, match="not a static strategy"):
        StaticPlan(StrategyKind.DYNAMIC, START, CFG)


def test_planner_runs_a_static_strategy_then_hovers() -> None:
    planner = Planner(ExploreConfig(strategy=StrategyKind.CIRCLE, static=CFG))
    msgs = [planner.decide(START) for _ in range(9)]
    assert [m.drone_state for m in msgs] == [DroneState.SENDING_ACTION] * 8 + [
        DroneState.DRONE_HOVERING]
    assert msgs[0].degree == 75 and msgs[7].degree == 30
    assert [m.header.seq for m in msgs] == list(range(1, 10))


def test_static_waypoints_follow_a_rescale() -> None:
    planner = Planner(ExploreConfig(strategy=StrategyKind.STAR, static=CFG))
    first = planner.decide(START)
    planner.rescale((START.x, START.y, 0.0), 2.0)
    back = planner.decide(START)
    nxt = planner.decide(START)
    assert (back.x, back.y) == pytest.approx((START.x, START.y))
    assert math.hypot(nxt.x - START.x, nxt.y - START.y) == pytest.approx(0.8)
    assert math.hypot(first.x - START.x, first.y - START.y) == pytest.approx(0.4)


def test_square_is_tum_ardrones_square_in_map_axes_heading_kept() -> None:
    """(issue 12) bench control's path: corners (+1, 0), (+1, +1), (0, +1), start, twice,
    in the map's axes from the start whatever its heading; the heading never changes."""
    wps = square_path(START, StaticConfig())
    corners = [(round(w.x - START.x, 9), round(w.y - START.y, 9)) for w in wps]
    assert corners == [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)] * 2
    assert all(w.yaw == START.yaw for w in wps)
    one = square_path(START, StaticConfig(square_m=0.5, square_laps=1))
    assert [(round(w.x - START.x, 9), round(w.y - START.y, 9)) for w in one] == [
        (0.5, 0.0), (0.5, 0.5), (0.0, 0.5), (0.0, 0.0)]
    with pytest.raises(ConfigError, match="square_laps"):
        StaticConfig(square_laps=0)


def test_the_planner_flies_the_square_then_hovers() -> None:
    p = Planner(ExploreConfig(strategy=StrategyKind.SQUARE))
    got = [p.decide(START) for _ in range(9)]
    assert [g.drone_state for g in got[:8]] == [DroneState.SENDING_ACTION] * 8
    assert (round(got[1].x - START.x, 6), round(got[1].y - START.y, 6)) == (1.0, 1.0)
    assert got[8].drone_state is DroneState.DRONE_HOVERING  # the path is done
