"""Target reached: reach distance once, stay within for the stay time, tracking GOOD."""

from __future__ import annotations

import math

from _states import make_state
from monoexplore.control.config import TargetConfig
from monoexplore.control.pid import Waypoint
from monoexplore.control.target import TARGET_REACHED, TargetPhase, TargetReachedRule

S_NS = 1_000_000_000
WP = Waypoint(1.0, 2.0, 1.0, 0.0)


def _rule(**kw) -> TargetReachedRule:
    r = TargetReachedRule(TargetConfig(**kw))
    r.reset(WP)
    return r


def _at(dx: float, t_s: float, **kw):
    return make_state(pos=(1.0 + dx, 2.0, 1.0), t_ns=int(t_s * S_NS), **kw)


def _run(rule, samples) -> list:
    return [e for dx, t, kw in samples if (e := rule.update(_at(dx, t, **kw), int(t * S_NS)))]


def test_reached_after_staying_within_for_the_stay_time() -> None:
    rule = _rule()
    samples = [(0.6, 0.0, {}), (0.3, 0.5, {}), (0.15, 1.0, {}), (0.4, 2.0, {}), (0.45, 2.9, {}),
               (0.3, 3.0, {}), (0.1, 3.5, {})]
    events = _run(rule, samples)
    assert len(events) == 1 and events[0].name == TARGET_REACHED
    assert events[0].header.stamp_ns == 3 * S_NS  # 2 s after first coming within 0.2 m
    assert events[0].detail["x"] == 1.0 and rule.reached


def test_leaving_the_stay_radius_starts_over() -> None:
    rule = _rule()
    events = _run(rule, [(0.1, 0.0, {}), (0.6, 1.0, {}), (0.3, 2.5, {}), (0.1, 3.0, {}),
                         (0.1, 4.9, {})])
    assert events == [] and rule.phase is TargetPhase.WITHIN
    assert len(_run(rule, [(0.1, 5.0, {})])) == 1


def test_needs_good_tracking_to_start_and_to_finish() -> None:
    rule = _rule()
    assert _run(rule, [(0.0, 0.0, {"good": False}), (0.0, 3.0, {"good": False})]) == []
    assert rule.phase is TargetPhase.APPROACHING
    assert _run(rule, [(0.0, 3.1, {}), (0.0, 5.2, {"good": False})]) == []
    assert len(_run(rule, [(0.0, 5.3, {})])) == 1
    relaxed = _rule(require_tracking=False)
    assert len(_run(relaxed, [(0.0, 0.0, {"good": False}), (0.0, 2.0, {"good": False})])) == 1


def test_yaw_must_match_too() -> None:
    rule = _rule()
    off = make_state(pos=(1.0, 2.0, 1.0), yaw=math.radians(8))
    assert rule.update(off, 0) is None and rule.phase is TargetPhase.APPROACHING


def test_stale_state_never_reaches() -> None:
    rule = _rule(stay_time_s=0.0)
    assert _run(rule, [(0.0, 0.0, {"stale": True}), (0.0, 1.0, {"stale": True})]) == []
