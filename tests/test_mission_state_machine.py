"""The mission state machine (thesis Fig. 4.7), the emergency recovery and task waypoints."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from monoexplore.control.config import TargetConfig
from monoexplore.errors import MonoexploreError
from monoexplore.fusion.types import EstimatorMode, FilterState, TrackingQuality
from monoexplore.messages import Direction, DroneState, Event, Header, Rotation, Strategy
from monoexplore.mission.emergency import Recovery, RecoveryConfig, RecoveryPhase, nearest_first
from monoexplore.mission.state_machine import (
    TRANSITIONS,
    LandingReason,
    MissionEvent,
    MissionState,
    MissionStateMachine,
    MissionTransition,
    next_state,
)
from monoexplore.mission.tasks import (
    WaypointSequence,
    task_waypoints,
    translation_steps,
    yaw_steps,
)

S, E = MissionState, MissionEvent
FLYING = [S.INITIALISING, S.HOVERING, S.MOVING, S.PTAM_TRACKING_LOST, S.PTAM_TRACKING_RECOVERING]


def run(*events: MissionEvent) -> MissionStateMachine:
    sm = MissionStateMachine()
    for k, e in enumerate(events):
        sm.fire(e, k)
    return sm


def test_nominal_cycle_of_fig_4_7():
    sm = run(E.INIT_DONE, E.TASK_RECEIVED, E.TARGET_REACHED, E.TASK_RECEIVED, E.TARGET_REACHED)
    assert sm.state is S.HOVERING
    assert [h[3] for h in sm.history] == [S.HOVERING, S.MOVING, S.HOVERING, S.MOVING, S.HOVERING]


def test_loss_goes_through_lost_then_recovering_then_hovering():
    sm = run(E.INIT_DONE, E.TASK_RECEIVED, E.TRACKING_LOST)
    assert sm.state is S.PTAM_TRACKING_LOST
    assert sm.fire(E.RECOVERY_STARTED) and sm.state is S.PTAM_TRACKING_RECOVERING
    assert not sm.fire(E.TASK_RECEIVED)  # no task while recovering: refused, nothing changes
    assert sm.state is S.PTAM_TRACKING_RECOVERING
    assert sm.fire(E.TRACKING_REGAINED) and sm.state is S.HOVERING


@pytest.mark.parametrize(("events", "reason"), [
    ((E.INIT_DONE, E.NOTHING_TO_EXPLORE), LandingReason.COMPLETE),
    ((E.INIT_DONE, E.NOTHING_PROVEN), LandingReason.LOST),
    ((E.INIT_DONE, E.TASK_RECEIVED, E.BATTERY_LOW), LandingReason.BATTERY),
    ((E.INIT_DONE, E.TIME_LIMIT), LandingReason.TIME_LIMIT),
    ((E.USER_LAND,), LandingReason.ABORTED),
    ((E.INIT_FAILED,), LandingReason.LOST),
    ((E.INIT_DONE, E.TRACKING_LOST, E.RECOVERY_STARTED, E.RECOVERY_FAILED), LandingReason.LOST),
])
def test_every_landing_rule_lands_with_its_reason(events, reason):
    sm = run(*events)
    assert sm.state is S.LANDING and sm.reason is reason
    assert sm.fire(E.TOUCHDOWN) and sm.state is S.LANDED and sm.reason is reason


def test_first_reason_wins_and_landed_is_final():
    sm = run(E.INIT_DONE, E.BATTERY_LOW, E.USER_LAND, E.TOUCHDOWN)
    assert sm.reason is LandingReason.BATTERY and sm.state is S.LANDED
    for e in E:
        assert not sm.fire(e)
    assert sm.state is S.LANDED


def test_user_battery_time_stale_land_from_every_flying_state():
    for state, ev in itertools.product(FLYING, (E.BATTERY_LOW, E.TIME_LIMIT, E.USER_LAND,
                                                E.SENSORS_STALE)):
        assert next_state(state, ev) is S.LANDING


def test_recovery_cannot_be_skipped_and_nothing_leaves_landing_but_touchdown():
    assert next_state(S.PTAM_TRACKING_LOST, E.TRACKING_REGAINED) is None
    assert next_state(S.PTAM_TRACKING_LOST, E.TASK_RECEIVED) is None
    assert {e for (s, e) in TRANSITIONS if s is S.LANDING} == {E.TOUCHDOWN}
    assert not any(s is S.LANDED for (s, _e) in TRANSITIONS)


# --- emergency recovery -------------------------------------------------------------------------

def rec_cfg(**kw) -> RecoveryConfig:
    return RecoveryConfig(**({"hover_s": 1.0, "wait_s": 2.0, "timeout_s": 20.0} | kw))


def sec(s: float) -> int:
    return int(s * 1e9)


def test_nearest_first_orders_by_horizontal_distance():
    pts = np.array([[3.0, 0, 5, 0], [1.0, 0, 0, 0], [0.0, 2, 1, 0]])
    assert nearest_first(pts, np.array([0.0, 0.0, 0.0])).tolist() == [1, 2, 0]


def test_remember_keeps_positions_spaced():
    r = Recovery(rec_cfg(spacing_m=0.3))
    for x in np.arange(0.0, 1.01, 0.05):
        r.remember(x, 0.0, 1.0, 0.0)
    xs = r.good_positions[:, 0]
    assert np.all(np.diff(xs) >= 0.3 - 1e-9) and len(xs) == 4


def test_recovery_hovers_then_flies_to_nearest_then_next_then_fails():
    r = Recovery(rec_cfg(timeout_s=10.0))
    r.remember(0.0, 0.0, 1.0, 0.0)
    r.remember(2.0, 0.0, 1.0, 0.5)
    here = np.array([1.8, 0.1, 1.0])
    r.start(0, here)
    assert r.phase is RecoveryPhase.HOVER and r.step(sec(0.5), here, 0.0, False) is None
    wp = r.step(sec(1.0), here, 0.0, False)  # hovered 1 s: fly to the nearest (2, 0)
    assert r.phase is RecoveryPhase.FLY and (wp.x, wp.yaw) == (2.0, 0.5)
    r.step(sec(3.0), np.array([2.0, 0.0, 1.0]), 0.5, False)
    assert r.phase is RecoveryPhase.WAIT
    wp = r.step(sec(5.0), np.array([2.0, 0.0, 1.0]), 0.5, False)  # waited 2 s: next candidate
    assert r.phase is RecoveryPhase.FLY and wp.x == 0.0
    r.step(sec(6.0), np.array([0.0, 0.0, 1.0]), 0.0, False)
    r.step(sec(8.0), np.array([0.0, 0.0, 1.0]), 0.0, False)  # no candidate left
    assert r.phase is RecoveryPhase.FAILED and r.finished


def test_recovery_timeout_and_regained():
    r = Recovery(rec_cfg(timeout_s=3.0))
    r.remember(5.0, 5.0, 1.0, 0.0)
    r.start(0, np.zeros(3))
    r.step(sec(1.0), np.zeros(3), 0.0, False)
    r.step(sec(3.1), np.zeros(3), 0.0, False)
    assert r.phase is RecoveryPhase.FAILED
    r.start(sec(10), np.zeros(3))
    r.step(sec(10.2), np.zeros(3), 0.0, True)
    assert r.phase is RecoveryPhase.DONE


def test_recovery_without_any_good_position_fails_instead_of_wandering():
    r = Recovery(rec_cfg())
    r.start(0, np.zeros(3))
    r.step(sec(1.0), np.zeros(3), 0.0, False)
    assert r.step(sec(1.1), np.zeros(3), 0.0, False) is None
    assert r.phase is RecoveryPhase.FAILED


# --- tasks --------------------------------------------------------------------------------------

def state(x=0.0, y=0.0, z=1.0, yaw=0.0) -> FilterState:
    v = np.zeros(10)
    v[0:3], v[8] = (x, y, z), yaw
    return FilterState(0, v, np.eye(10), EstimatorMode.VISUAL, TrackingQuality.GOOD, 1.0, 1.0,
                       0.01, 0.0, z)


def test_translation_steps_are_evenly_spaced_and_end_at_goal():
    pts = translation_steps(np.zeros(3), np.array([1.2, 0.0, 0.0]), 0.5)
    assert len(pts) == 3 and np.allclose(pts[-1], [1.2, 0, 0])
    assert np.allclose(np.diff([p[0] for p in pts]), 0.4)


@pytest.mark.parametrize(("y0", "y1", "rot", "total"), [
    (0.0, math.pi / 2, Rotation.ANTICLOCKWISE, math.pi / 2),
    (0.0, math.pi / 2, Rotation.CLOCKWISE, -3 * math.pi / 2),
    (0.0, -math.pi / 4, Rotation.ANTICLOCKWISE, 7 * math.pi / 4),
])
def test_yaw_steps_follow_the_rotation_direction(y0, y1, rot, total):
    steps = yaw_steps(y0, y1, rot, math.radians(20))
    turned = sum(math.remainder(b - a, 2 * math.pi) for a, b in zip([y0, *steps], steps,
                                                                      strict=False))
    assert turned == pytest.approx(total)
    assert math.isclose(math.remainder(steps[-1] - y1, 2 * math.pi), 0.0, abs_tol=1e-12)
    assert len(steps) == math.ceil(abs(total) / math.radians(20) - 1e-9)


def strategy(x, y, degree, rot=Rotation.ANTICLOCKWISE) -> Strategy:
    return Strategy(Header(1, 0, "map"), DroneState.SENDING_ACTION, x, y, 1.0, 0.0, 1.0,
                    Direction.FORWARD, degree, rot)


def test_task_translates_at_current_heading_then_turns():
    wps = task_waypoints(state(), strategy(1.0, 0.0, 40), 0.5, math.radians(20))
    assert [round(w.x, 6) for w in wps] == [0.5, 1.0, 1.0, 1.0]
    assert [round(math.degrees(w.yaw)) for w in wps] == [0, 0, 20, 40]


def test_waypoint_sequence_passes_intermediates_and_ends_with_the_rule():
    wps = task_waypoints(state(), strategy(1.0, 0.0, 0), 0.5, math.radians(20))
    seq = WaypointSequence(wps, TargetConfig(stay_time_s=1.0), 0.25, math.radians(8))
    assert seq.update(state(0.0), 0).x == 0.5
    assert seq.update(state(0.4), sec(1)).x == 1.0  # within 0.25 m of 0.5: passed
    assert seq.update(state(1.0), sec(2)) is not None  # reached once, must stay 1 s
    assert seq.update(state(1.05), sec(3.1)) is None  # stayed: done


def test_task_follows_a_planned_path_through_its_corners():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    wps = task_waypoints(state(), strategy(1.0, 1.0, 0), 0.5, math.radians(20), path)
    assert [(round(w.x, 6), round(w.y, 6)) for w in wps] == [(0.5, 0), (1, 0), (1, 0.5), (1, 1)]


def test_recovery_with_nothing_remembered_holds_where_it_was_lost_and_waits() -> None:
    """Lost right after autoInit (no good pose yet): hold the loss pose, wait to relocalise
    (``wait_s``), then fail -- never wander, but do not land at once either."""
    r = Recovery(rec_cfg())
    here = np.array([0.4, -0.2, 1.1])
    r.start(0, here, 0.7)
    r.step(sec(1.0), here, 0.7, False)  # hovered: "fly" to the only candidate, here
    wp = r.step(sec(1.1), here, 0.7, False)
    assert r.phase in (RecoveryPhase.FLY, RecoveryPhase.WAIT)
    assert wp is None or (wp.x, wp.y, wp.yaw) == (0.4, -0.2, 0.7)
    r.step(sec(1.2), here, 0.7, True)  # relocalised while holding
    assert r.phase is RecoveryPhase.DONE
    r.start(sec(10), here, 0.7)
    for k in range(1, 100):
        r.step(sec(10 + 0.1 * k), here, 0.7, False)
    assert r.phase is RecoveryPhase.FAILED  # waited there, nothing came back


def test_a_mission_transition_travels_as_an_event_and_comes_back_typed():
    """Issue 12: /mission/state is typed at both ends; the wire keeps the Event schema (the
    recordings' readers see the same detail keys as before)."""
    h = Header(0, 5_000_000_000, "map")
    t = MissionTransition(MissionState.HOVERING, MissionState.LANDING, MissionEvent.BATTERY_LOW,
                          "battery_reserve", {"battery_pct": 19.5})
    e = t.to_event(h)
    assert e.name == "mission_state" and e.header == h
    assert e.detail == {"from": "hovering", "to": "landing", "event": "battery_low",
                        "battery_pct": 19.5, "stop_reason": "battery_reserve"}
    assert MissionTransition.from_event(e) == t
    plain = MissionTransition(MissionState.MOVING, MissionState.HOVERING,
                              MissionEvent.TARGET_REACHED)
    assert "stop_reason" not in plain.to_event(h).detail
    assert MissionTransition.from_event(plain.to_event(h)) == plain
    with pytest.raises(MonoexploreError, match="malformed transition"):
        MissionTransition.from_event(Event(h, "mission_state", {"from": "hovering",
                                                                "to": "flying", "event": "x"}))
