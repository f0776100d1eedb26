"""(issue 11) The fused pose against the navdata odometry: a SLAM that tracks the wrong thing
(a pose stuck while the drone flies on) is noticed, and the mission stops flying on that map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monoexplore.errors import ConfigError
from monoexplore.messages import (
    Event,
    FlightState,
    Header,
    Image,
    Navdata,
    SlamReport,
    SlamState,
    TrackingQuality,
)
from monoexplore.mission.consistency import ConsistencyConfig, PoseOdometryCheck
from monoexplore.mission.emergency import RecoveryPhase
from monoexplore.mission.state_machine import LandingReason, MissionState
from test_scale_recovery import _comm, _good_frames

MS = 1_000_000


def _fly(check: PoseOdometryCheck, seconds: float, v_head: tuple[float, float],
         nav_yaw: float, map_yaw: float, pose_moves: bool = True, t0: int = 0,
         xy0: tuple[float, float] = (0.0, 0.0)) -> list[tuple[int, bool]]:
    """Navdata at 200 Hz with velocities ``v_head`` (heading frame) and gyro yaw ``nav_yaw``;
    the fused pose at 50 Hz in a map frame whose yaw is ``map_yaw`` (the drone's true
    heading in the map); ``pose_moves`` False: the fused pose stays put (a stuck SLAM)."""
    c, s = math.cos(map_yaw), math.sin(map_yaw)
    v_map = (c * v_head[0] - s * v_head[1], s * v_head[0] + c * v_head[1])
    out = []
    for k in range(1, int(seconds * 200) + 1):
        t = t0 + k * 5 * MS
        check.on_nav(t, v_head[0], v_head[1], nav_yaw)
        if k % 4 == 0:
            dt = (t - t0) * 1e-9 if pose_moves else 0.0
            check.on_pose(t, xy0[0] + v_map[0] * dt, xy0[1] + v_map[1] * dt, map_yaw)
            out.append((t, check.update(t)))
    return out


@settings(max_examples=40, deadline=None)
@given(vx=st.floats(-0.6, 0.6), vy=st.floats(-0.6, 0.6), nav_yaw=st.floats(-3.1, 3.1),
       map_yaw=st.floats(-3.1, 3.1))
def test_a_pose_that_moves_as_the_odometry_says_is_consistent(vx, vy, nav_yaw, map_yaw):
    check = PoseOdometryCheck()
    ticks = _fly(check, 6.0, (vx, vy), nav_yaw, map_yaw)
    assert not any(tripped for _, tripped in ticks)
    assert check.last_residual is not None and check.last_residual < 1e-3
    assert check.last_travel_m == pytest.approx(3.0 * math.hypot(vx, vy), abs=0.01)


def test_a_stuck_pose_while_the_drone_flies_on_trips_after_the_window_and_the_hold():
    cfg = ConsistencyConfig(window_s=3.0, max_residual_m=0.45, relative=0.2, hold_s=1.0)
    check = PoseOdometryCheck(cfg)
    ticks = _fly(check, 6.0, (0.3, 0.0), nav_yaw=0.4, map_yaw=-1.0, pose_moves=False)
    first = next(t for t, tripped in ticks if tripped)
    # residual 0.9 m once the 3 s window is full (> 0.45 + 0.2 * 0.9); 1 s above it after
    assert first * 1e-9 == pytest.approx(3.0 + 1.0, abs=0.03)
    assert check.last_residual == pytest.approx(0.9, abs=0.01)


def test_below_the_bound_it_never_trips():
    # a 30 % scale error at 0.3 m/s: 0.27 m over 3 s, inside 0.45 + 0.2 * 0.9
    check = PoseOdometryCheck()
    for k in range(1, 1201):
        t = k * 5 * MS
        check.on_nav(t, 0.3, 0.0, 0.0)
        if k % 4 == 0:
            check.on_pose(t, 1.3 * 0.3 * t * 1e-9, 0.0, 0.0)
            assert not check.update(t)
    assert check.last_residual == pytest.approx(0.27, abs=0.01)


def test_reset_a_navdata_gap_and_bad_samples_restart_the_window():
    check = PoseOdometryCheck()
    ticks = _fly(check, 2.5, (0.3, 0.0), 0.0, 0.0, pose_moves=False)
    assert check.residual() is None and not any(tr for _, tr in ticks)  # window not full
    check.on_nav(ticks[-1][0] + 5 * MS, float("nan"), 0.0, 0.0)  # ignored
    check.on_pose(ticks[-1][0] + 5 * MS, float("nan"), 0.0, 0.0)
    t_gap = ticks[-1][0] + 800 * MS  # 0.8 s without navdata: a new window
    check.on_nav(t_gap, 0.3, 0.0, 0.0)
    assert len(check._nt) == 1 and check.residual() is None
    check.reset()
    assert check.residual() is None and check.last_residual is None


def test_disabled_never_trips_and_bad_config_is_refused():
    check = PoseOdometryCheck(ConsistencyConfig(enabled=False))
    assert not any(tr for _, tr in _fly(check, 6.0, (0.4, 0.0), 0.0, 0.0, pose_moves=False))
    with pytest.raises(ConfigError, match=r"consistency\.window_s"):
        ConsistencyConfig(window_s=0.0)
    with pytest.raises(ConfigError, match=r"consistency\.relative"):
        ConsistencyConfig(relative=float("nan"))


# --- the mission's answer ----------------------------------------------------------------
def _run_stuck(comm, bus, clock, seconds: float, t0: int = 0) -> int:
    """50 Hz ticks: navdata says the drone flies forward at 0.3 m/s, the fused pose (the
    test filter) stays where it is, the SLAM says tracking good."""
    t = t0
    for _ in range(int(seconds * 50)):
        t += 20 * MS
        clock.set_ns(t)
        bus.publish("/drone/navdata", Navdata(Header(0, t, "base_link"), 0, 0, 0, 0.3, 0, 0,
                                              1.2, 90.0, FlightState.FLYING))
        bus.publish("/drone/image", Image(Header(0, t, "camera"), np.zeros((2, 2), np.uint8)))
        _good_frames(bus, t)
        comm.tick(t)
    return t


def _events(bus) -> list[Event]:
    seen: list[Event] = []
    bus.subscribe("/events", seen.append)
    return seen


def test_a_stuck_pose_starts_a_new_map_in_the_air():
    clock, bus, comm, _fusion, states = _comm()
    seen = _events(bus)
    _run_stuck(comm, bus, clock, 5.0)
    assert states == ["reinitialising"] and comm.executive.reinits == 1
    assert comm.executive.pose_inconsistencies == 1
    ev = [e for e in seen if e.name == "pose_inconsistent"]
    assert len(ev) == 1 and ev[0].detail["residual_m"] > 0.6
    assert "slam_reset" in [e.name for e in seen]


def test_a_stuck_pose_with_no_reinit_left_lands_as_lost():
    clock, bus, comm, _fusion, states = _comm(max_reinits=0)
    _run_stuck(comm, bus, clock, 5.0)
    assert states == ["landing"] and comm.sm.state is MissionState.LANDING
    assert comm.sm.reason is LandingReason.LOST
    assert comm.executive.stop_reason == "pose_inconsistent"


def test_a_relocation_restarts_the_window_but_a_rescale_does_not():
    clock, bus, comm, _fusion, states = _comm()
    t = _run_stuck(comm, bus, clock, 3.2)  # window full, 0.2 s above the bound
    bus.publish("/events", Event(Header(0, t, "map"), "pose_relocated", {"dx_m": 0.1}))
    t = _run_stuck(comm, bus, clock, 3.0, t)  # the window refills: not yet
    assert states == [] and comm.executive.pose_inconsistencies == 0
    t = _run_stuck(comm, bus, clock, 1.0, t)
    assert states == ["reinitialising"]

    clock, bus, comm, _fusion, states = _comm()
    t = _run_stuck(comm, bus, clock, 3.2)
    bus.publish("/events", Event(Header(0, t, "map"), "rescale", {"ratio": 1.2}))
    _run_stuck(comm, bus, clock, 0.5, t)  # a rescale is no excuse: the window goes on
    assert states == ["reinitialising"]


def test_the_anchor_is_a_confirmed_pose_and_expected_xy_follows_the_odometry():
    check = PoseOdometryCheck()
    ticks = _fly(check, 4.0, (0.3, 0.1), nav_yaw=0.5, map_yaw=-0.7)  # consistent flight
    assert not any(tr for _, tr in ticks) and check.anchor is not None
    t_end = ticks[-1][0]
    x_end = 0.3 * 4.0, 0.1 * 4.0  # in the heading frame; the map frame turns it by -0.7
    c, s = math.cos(-0.7), math.sin(-0.7)
    at_end = (c * x_end[0] - s * x_end[1], s * x_end[0] + c * x_end[1])
    ex = check.expected_xy()
    assert ex is not None and math.dist(ex, at_end) < 0.01
    # now the fused pose sticks where it is while the drone flies on
    ticks = _fly(check, 5.0, (0.3, 0.1), nav_yaw=0.5, map_yaw=-0.7, pose_moves=False,
                 t0=t_end, xy0=at_end)
    assert any(tr for _, tr in ticks)
    flown = (ticks[-1][0] - t_end) * 1e-9  # to the end of the 5 s
    truth = (at_end[0] + flown * (c * 0.3 - s * 0.1), at_end[1] + flown * (s * 0.3 + c * 0.1))
    ex = check.expected_xy()
    assert ex is not None and math.dist(ex, truth) < 0.02  # not the stuck pose: the drone
    assert math.dist(at_end, truth) > 0.8


def test_an_inconsistent_pose_is_moved_to_where_the_odometry_says():
    clock, bus, comm, fusion, _states = _comm()
    seen = _events(bus)
    from test_scale_recovery import _run

    t = _run(clock, bus, comm, 3.5)  # hovering, consistent: an anchor at (0.5, -0.3)
    assert comm.executive.consistency.anchor is not None
    t1 = _run_stuck(comm, bus, clock, 5.0, t)
    ev = next(e for e in seen if e.name == "pose_inconsistent")
    flown = 0.3 * (ev.header.stamp_ns - t) * 1e-9  # forward at yaw 0 from the anchor
    assert fusion.relocated and fusion.relocated[0][2] == "pose_inconsistent"
    x, y, _ = fusion.relocated[0]
    assert x == pytest.approx(0.5 + flown, abs=0.03) and y == pytest.approx(-0.3, abs=0.01)
    assert ev.detail["relocated_to"] == [pytest.approx(x, abs=1e-3), pytest.approx(y, abs=1e-3),
                                         0.0]  # the gyro's yaw with the anchor's offset
    assert fusion.relocated_yaw == [0.0]
    assert t1 > t


def _status(bus, t: int, quality: str, map_id: int) -> None:
    bus.publish("/slam/status", SlamReport(Header(0, t, "slam"), SlamState.TRACKING,
                                           TrackingQuality(quality), map_id, 200, False))


def _tick(clock, bus, comm, seconds: float, t: int, quality: str, map_id: int) -> int:
    for _ in range(int(seconds * 50)):
        t += 20 * MS
        clock.set_ns(t)
        bus.publish("/drone/navdata", Navdata(Header(0, t, "base_link"), 0, 0, 0, 0, 0, 0, 1.2,
                                              90.0, FlightState.HOVERING))
        bus.publish("/drone/image", Image(Header(0, t, "camera"), np.zeros((2, 2), np.uint8)))
        _status(bus, t, quality, map_id)
        comm.tick(t)
    return t


def test_a_new_untrusted_map_is_not_a_recovery_but_the_lost_map_or_a_trusted_one_is():
    """gen-16 (training): after a blind turn into a plain wall the SLAM began a new map there;
    good tracking on it ended the recovery in 0.02 s, before any flight back to the view that
    tracked, and 30-40 s of failed scale recovery followed on it."""
    for new_map, std, regained in ((True, None, False), (True, 0.03, True),
                                   (False, None, True)):
        clock, bus, comm, fusion, states = _comm()
        t = _tick(clock, bus, comm, 0.5, 0, "good", 1)
        t = _tick(clock, bus, comm, 1.0, t, "lost", 1)
        assert comm.sm.state is MissionState.PTAM_TRACKING_RECOVERING
        fusion.xy = (2.0, -0.3)  # lost 1.5 m from the view that tracked (the test filter
        # does not fly: the recovery never reaches it)
        fusion.std = std  # None: the new map has no alignment yet
        t = _tick(clock, bus, comm, 0.6, t, "good", 2 if new_map else 1)  # still hovering
        assert (comm.sm.state is not MissionState.PTAM_TRACKING_RECOVERING) is regained, (
            new_map, std, states)
    # ... the new map counts once the recovery stands at a candidate (the view that tracked)
    clock, bus, comm, fusion, states = _comm()
    t = _tick(clock, bus, comm, 0.5, 0, "good", 1)
    t = _tick(clock, bus, comm, 1.0, t, "lost", 1)
    fusion.xy, fusion.std = (2.0, -0.3), None
    t = _tick(clock, bus, comm, 0.6, t, "good", 2)
    assert comm.sm.state is MissionState.PTAM_TRACKING_RECOVERING
    comm.executive.recovery.phase = RecoveryPhase.WAIT
    _tick(clock, bus, comm, 0.1, t, "good", 2)
    assert comm.sm.state is not MissionState.PTAM_TRACKING_RECOVERING


def test_a_fused_yaw_that_turns_away_from_the_gyro_trips_and_expected_yaw_is_the_gyros():
    """gen-2015 (22 Dec): fused yaw - gyro yaw went from 14.5 to -24 deg in 8 s; the
    displacement residual cannot see it (it turns the odometry by the current offset)."""
    check = PoseOdometryCheck()
    ticks = _fly(check, 4.0, (0.2, 0.0), nav_yaw=0.3, map_yaw=0.55)  # offset 0.25 rad
    assert not any(tr for _, tr in ticks) and check.anchor is not None
    t = ticks[-1][0]
    # the map yaw (the SLAM's) turns by 20 deg while the gyro's does not; positions move
    # consistently with the *new* yaw, so only the yaw check can see it
    bad = 0.55 + math.radians(20.0)
    ticks = _fly(check, 3.0, (0.2, 0.0), nav_yaw=0.3, map_yaw=bad, t0=t)
    first = next(tt for tt, tr in ticks if tr)
    # at once above 10 deg, then the hold
    assert (first - t) * 1e-9 == pytest.approx(check.config.hold_s, abs=0.1)
    assert check.last_yaw_dev_deg == pytest.approx(20.0, abs=0.5)
    assert check.expected_yaw() == pytest.approx(0.55, abs=1e-6)  # gyro 0.3 + offset 0.25


def test_slow_gyro_drift_does_not_trip():
    check = PoseOdometryCheck()
    t, yaw_map = 0, 0.0
    for k in range(1, 60 * 200 + 1):  # 60 s hovering; the fused yaw drifts 0.1 deg/s away
        t = k * 5 * MS
        check.on_nav(t, 0.0, 0.0, 0.0)
        if k % 4 == 0:
            yaw_map = math.radians(0.1) * t * 1e-9
            check.on_pose(t, 0.0, 0.0, yaw_map)
            assert not check.update(t)
    assert check.last_yaw_dev_deg is not None and check.last_yaw_dev_deg < 1.0  # it follows


def test_recovery_states_that_restart_each_other_are_bounded():
    """gen-7 (training, 22 Dec): recovery -> 'regained' on an unscaled map -> scale recovery
    -> lost -> recovery ... for over 100 s; each state's own timeout restarted every time.
    Past mission.untrusted_limit_s without a tracked, trusted map: a new map in the air."""
    clock, bus, comm, fusion, states = _comm()
    t = _tick(clock, bus, comm, 0.5, 0, "good", 1)  # trusted
    fusion.std = None  # from now on no map has a trusted scale
    limit = comm.cfg.mission.untrusted_limit_s
    cycles = 0
    while comm.sm.state is not MissionState.REINITIALISING and t < (limit + 20) * 1e9:
        t = _tick(clock, bus, comm, 2.0, t, "good", 2)  # "regained", then scale recovery
        t = _tick(clock, bus, comm, 1.0, t, "lost", 2)  # ... which loses tracking again
        cycles += 1
    assert comm.sm.state is MissionState.REINITIALISING and cycles >= 3
    assert limit <= t * 1e-9 <= limit + 3.5
    assert "scale_recovery" in states and "ptam_tracking_recovering" in states


def test_past_the_reinit_budget_the_unbounded_cycle_lands():
    clock, bus, comm, fusion, _states = _comm(max_reinits=0)
    t = _tick(clock, bus, comm, 0.5, 0, "good", 1)
    fusion.std = None
    while comm.sm.state not in (MissionState.LANDING, MissionState.LANDED) and t < 80e9:
        t = _tick(clock, bus, comm, 2.0, t, "good", 2)
        t = _tick(clock, bus, comm, 1.0, t, "lost", 2)
    assert comm.sm.state is MissionState.LANDING
    assert comm.executive.stop_reason == "untrusted_too_long"
    assert comm.sm.reason is LandingReason.LOST
