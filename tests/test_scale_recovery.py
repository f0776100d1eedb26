"""Scale recovery (issue 11): a map without a trusted metric scale is never explored; the
mission holds, excites the scale with vertical moves, and resumes or lands in bounded time."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from monoexplore.bus import Bus
from monoexplore.clock import SimClock
from monoexplore.control import PidController
from monoexplore.fusion.types import EstimatorMode, FilterState, S
from monoexplore.messages import (
    CmdVel,
    Event,
    FlightState,
    Header,
    Image,
    Navdata,
    SlamReport,
    SlamState,
    TrackingQuality,
)
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.nodes import ControlNode
from monoexplore.mission.scale_recovery import (
    TRANSITIONS,
    ScalePhase,
    ScaleRecovery,
    ScaleRecoveryConfig,
    excitation_heights,
    scale_trusted,
)
from monoexplore.mission.state_machine import LandingReason, MissionEvent, MissionState
from monoexplore.mission.topics import mission_registry

MS = 1_000_000


def fstate(t_ns: int = 0, z: float = 1.2, scale: float | None = 1.0,
           std: float | None = 0.02, xy: tuple[float, float] = (0.5, -0.3)) -> FilterState:
    x = np.zeros(10)
    x[:3] = (*xy, z)
    return FilterState(t_ns, x, np.eye(10), EstimatorMode.VISUAL, TrackingQuality.GOOD, scale,
                       1.0, std, 0.0, z)



def _call(comm, t: int, step) -> None:
    """Run one of the executive's own steps at ``t`` on the node's inputs, as a tick would,
    and carry out what it answers (a test reaching into one step of the state machine)."""
    ex = comm.executive
    ex._begin(comm.inputs(t))
    step(t)
    comm._carry_out(ex._end(), t)

def test_trust_needs_an_alignment_and_a_converged_scale() -> None:
    assert scale_trusted(fstate(), 0.1)
    assert not scale_trusted(fstate(scale=None, std=None), 0.1)  # no alignment (map reset)
    assert not scale_trusted(fstate(std=0.29), 0.1)  # aligned on one pair only
    assert not scale_trusted(fstate(std=float("nan")), 0.1)


def test_excitation_stays_inside_the_height_guards() -> None:
    cfg = ScaleRecoveryConfig(move_m=0.6, min_height_m=0.6, max_height_m=2.0)
    assert excitation_heights(1.0, cfg) == pytest.approx((1.6, 1.0))
    assert excitation_heights(1.8, cfg) == pytest.approx((2.0, 1.4))  # ceiling guard: down
    assert excitation_heights(0.3, cfg) == pytest.approx((1.2, 0.6))


def test_every_active_phase_can_finish_or_fail() -> None:
    for phase in (ScalePhase.SETTLE, ScalePhase.UP, ScalePhase.DOWN):
        assert TRANSITIONS[(phase, _trusted())] is ScalePhase.DONE
        assert TRANSITIONS[(phase, _timeout())] is ScalePhase.FAILED


def _trusted():
    from monoexplore.mission.scale_recovery import ScaleInput
    return ScaleInput.TRUSTED


def _timeout():
    from monoexplore.mission.scale_recovery import ScaleInput
    return ScaleInput.TIMEOUT


def _fly(rec: ScaleRecovery, trusted_after_s: float | None, seconds: float) -> list[float]:
    """Step at 50 Hz with a drone that reaches each target height at once; the heights held."""
    z, heights = 1.0, []
    for k in range(int(seconds * 50)):
        t = k * 20 * MS
        trusted = trusted_after_s is not None and t * 1e-9 >= trusted_after_s
        wp = rec.step(t, fstate(t, z=z, std=0.05 if trusted else None), trusted)
        if wp is None:
            break
        heights.append(wp.z)
        z = wp.z
    return heights


def test_recovery_moves_up_and_down_until_the_scale_is_trusted() -> None:
    rec = ScaleRecovery(ScaleRecoveryConfig(settle_s=1.0, trusted_hold_s=1.0))
    rec.start(0, fstate(0, z=1.0))
    heights = _fly(rec, trusted_after_s=5.0, seconds=30.0)
    assert rec.phase is ScalePhase.DONE
    assert {round(h, 3) for h in heights} == {1.0, 1.6}  # hold, up 0.6 m, back down ...
    assert rec.moves >= 3
    assert len(heights) == pytest.approx(6.0 * 50, abs=2)  # trusted at 5 s, held 1 s


def test_recovery_fails_in_bounded_time_without_a_scale() -> None:
    rec = ScaleRecovery(ScaleRecoveryConfig(timeout_s=12.0))
    rec.start(0, fstate(0, z=1.0))
    heights = _fly(rec, trusted_after_s=None, seconds=60.0)
    assert rec.phase is ScalePhase.FAILED
    assert len(heights) == pytest.approx(12.0 * 50, abs=2)


class _Fusion:
    """A filter whose scale is trusted or not, as the test says."""

    def __init__(self) -> None:
        self.std: float | None = 0.02
        self.xy = (0.5, -0.3)
        self.relocated: list[tuple[float, float, str]] = []
        self.relocated_yaw: list[float | None] = []

    def relocate(self, x: float, y: float, why: str, yaw: float | None = None) -> None:
        self.relocated.append((x, y, why))
        self.relocated_yaw.append(yaw)
        self.xy = (x, y)

    def predicted(self, now_ns: int) -> FilterState:
        return fstate(now_ns, scale=None if self.std is None else 1.0, std=self.std,
                      xy=self.xy)

    current = predicted


def _comm(**mission: object):
    import dataclasses

    from monoexplore.mission.communication import CommunicationNode

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    fusion = _Fusion()
    cfg = MissionConfig()
    cfg = dataclasses.replace(cfg, mission=dataclasses.replace(cfg.mission, **mission))
    comm = CommunicationNode(bus, fusion, ControlNode(bus, fusion, PidController()), cfg)
    states: list[str] = []
    bus.subscribe("/mission/state", lambda e: states.append(e.detail["to"]))
    ex = comm.executive
    ex.sm.state, ex.started, ex._airborne_once = MissionState.HOVERING, True, True
    ex.took_off = comm._auto_sent = True
    ex.takeoff_ns = 0
    return clock, bus, comm, fusion, states


def _good_frames(bus: Bus, t_ns: int, quality: str = "good") -> None:
    bus.publish("/slam/status", SlamReport(Header(0, t_ns, "slam"), SlamState.TRACKING,
                                           TrackingQuality(quality), 1, 200, False))


def _run(clock, bus, comm, seconds: float, t0: int = 0, quality: str = "good",
         before=None) -> int:
    """50 Hz ticks of hovering navdata, an image and a SLAM status of ``quality``;
    ``before(t)`` first in each tick."""
    t = t0
    for _ in range(int(seconds * 50)):
        t += 20 * MS
        clock.set_ns(t)
        if before is not None:
            before(t)
        # the gyro's yaw turns with the drone (a filter that turns: the test's _TurningFusion)
        yaw = float(getattr(comm.fusion, "yaw", 0.0))
        bus.publish("/drone/navdata", Navdata(Header(0, t, "base_link"), 0, 0, yaw, 0, 0, 0,
                                              1.2, 90.0, FlightState.HOVERING))
        bus.publish("/drone/image", Image(Header(0, t, "camera"), np.zeros((2, 2), np.uint8)))
        _good_frames(bus, t, quality)
        comm.tick(t)
    return t


def test_an_unscaled_map_sends_the_mission_to_scale_recovery_and_back() -> None:
    clock, bus, comm, fusion, states = _comm()
    fusion.std = None  # a SLAM map reset: no alignment
    t = _run(clock, bus, comm, 1.0)
    assert comm.sm.state is MissionState.SCALE_RECOVERY and states == ["scale_recovery"]
    target = comm.control.pid.target
    assert target is not None  # it holds a position, it does not drift or fly a task
    fusion.std = 0.03
    _run(clock, bus, comm, 2.0, t)
    assert states == ["scale_recovery", "hovering"]
    assert comm.executive.unscaled_flight_s == 0.0


def test_a_scale_that_never_comes_back_lands_the_drone() -> None:
    clock, bus, comm, fusion, states = _comm(max_reinits=0)
    fusion.std = 0.5  # aligned, but the scale does not converge
    _run(clock, bus, comm, comm.cfg.scale_recovery.timeout_s + 2.0)
    assert states[:2] == ["scale_recovery", "landing"]
    assert comm.sm.reason is LandingReason.LOST
    assert comm.executive.stop_reason == "scale_recovery_failed"


def _events(bus: Bus) -> list[Event]:
    seen: list[Event] = []
    bus.subscribe("/events", seen.append)
    return seen


def test_a_failed_scale_recovery_starts_a_new_map_in_the_air_that_restores_the_scale() -> None:
    clock, bus, comm, fusion, states = _comm()
    seen = _events(bus)
    fusion.std = 0.5
    t = _run(clock, bus, comm, comm.cfg.scale_recovery.timeout_s + 1.0)
    assert states == ["scale_recovery", "reinitialising"] and comm.executive.reinits == 1
    fusion.std = 0.03  # the new map's scale converges
    _run(clock, bus, comm, 20.0, t)
    assert states == ["scale_recovery", "reinitialising", "hovering"]
    names = [e.name for e in seen]
    assert "slam_reset" in names  # a new map ...
    assert not any(e.name == "drone_command" and e.detail.get("action") == "takeoff"
                   for e in seen)  # ... started in the air
    assert comm.executive.stop_reason is None


def test_a_scale_that_never_comes_back_is_retried_on_new_maps_then_lands() -> None:
    clock, bus, comm, fusion, states = _comm()
    fusion.std = 0.5
    _run(clock, bus, comm, 3 * (comm.cfg.scale_recovery.timeout_s + 20.0))
    assert comm.executive.reinits == comm.cfg.mission.max_reinits == 2
    assert states == ["scale_recovery", "reinitialising", "hovering"] * 2 + [
        "scale_recovery", "landing", "landed"][:len(states) - 6]
    assert comm.executive.stop_reason == "scale_recovery_failed"


def test_a_new_map_that_never_initialises_lands_after_turning_to_other_views() -> None:
    clock, bus, comm, fusion, _states = _comm()
    fusion.std = 0.5
    t = _run(clock, bus, comm, comm.cfg.scale_recovery.timeout_s + 1.0)
    assert comm.sm.state is MissionState.REINITIALISING
    yaws: set[float] = set()

    def note_yaw(_t: int) -> None:
        target = comm.control.pid.target
        if target is not None:
            yaws.add(round(target.yaw, 2))

    _run(clock, bus, comm, 120.0, t, quality="lost", before=note_yaw)
    assert comm.sm.state in (MissionState.LANDING, MissionState.LANDED)
    assert comm.executive.stop_reason == "reinit_failed" and comm.sm.reason is LandingReason.LOST
    assert comm.executive.autoinit.attempts == comm.cfg.control.autoinit.max_attempts
    # it turned between attempts (a plain wall fails every time), each time a quarter turn
    # from where it faced (this filter's heading never moves, so always to +90 degrees)
    assert yaws == {0.0, round(math.pi / 2, 2)}


def test_a_rescale_jump_during_scale_recovery_is_not_chased_by_the_controller() -> None:
    """gen-1011 (test room, crashed at 2.5 m/s): a rescale of a map with scale rel. std 0.5
    moved the fused position by 17 m during the scale recovery and the PID flew full tilt
    back to its hold point, into a wall. While the scale is not trusted, x, y are held by the
    drone's own hover: no horizontal command whatever the filter says."""
    clock, bus, comm, fusion, _states = _comm()
    cmds: list[CmdVel] = []
    bus.subscribe("/cmd_vel", cmds.append)
    # this harness sends navdata at 50 Hz, below its liveness minimum (the control node
    # would hover on stale input whatever the fix): count it as live
    comm.control.live = SimpleNamespace(check=lambda _t: SimpleNamespace(ok=True))
    fusion.std = 0.5  # aligned, scale far from converged
    t = _run(clock, bus, comm, 1.0, before=lambda _t: comm.control.tick(_t) and None)
    assert comm.sm.state is MissionState.SCALE_RECOVERY
    fusion.xy = (1.0, -17.2)  # the rescale's jump

    def tick(t_ns: int) -> None:
        comm.control.tick(t_ns)

    _run(clock, bus, comm, 2.0, t, before=tick)
    moving = [c for c in cmds[-100:] if abs(c.linear_x) > 1e-9 or abs(c.linear_y) > 1e-9]
    assert len(cmds) >= 100 and not moving
    target = comm.control.pid.target  # the hold point is 17 m from the jumped fused pose:
    assert target is not None and math.hypot(target.x - 1.0, target.y + 17.2) > 10.0
    raw = comm.control.pid.update(fusion.predicted(t), t)  # what a PID alone would command
    assert math.hypot(raw.linear_x, raw.linear_y) > 0.5


def test_recovery_points_are_remembered_only_on_a_map_with_a_trusted_scale() -> None:
    clock, bus, comm, fusion, _states = _comm()
    fusion.std = 0.5  # aligned, not converged: hovering falls into SCALE_RECOVERY ...
    t = _run(clock, bus, comm, 2.0)
    comm.sm.state = MissionState.HOVERING  # ... test _hovering's bookkeeping on its own
    _call(comm, t, comm.executive._remember)
    assert len(comm.executive.recovery.good_positions) == 0
    fusion.std = 0.02
    _call(comm, t + 20 * MS, comm.executive._remember)
    assert len(comm.executive.recovery.good_positions) == 1


def test_the_control_node_holds_x_y_by_hover_only_when_asked() -> None:
    from monoexplore.control import Waypoint

    clock, bus, comm, _fusion, _states = _comm()
    far = Waypoint(10.0, 0.0, 1.2, 0.0)

    def tick(t_ns: int) -> CmdVel:
        clock.set_ns(t_ns)
        bus.publish("/drone/navdata", Navdata(Header(0, t_ns, "base_link"), 0, 0, 0, 0, 0, 0,
                                              1.2, 90.0, FlightState.HOVERING))
        return comm.control.tick(t_ns)

    comm.control.hold(far, 0)
    cmd = tick(20 * MS)
    assert cmd.linear_x != 0.0 or cmd.linear_y != 0.0  # the PID flies to it
    comm.control.hold(far, 0, hover_xy=True)
    cmd = tick(40 * MS)
    assert (cmd.linear_x, cmd.linear_y) == (0.0, 0.0)
    comm.control.hold(far, 0)  # and a later plain hold flies again
    assert tick(60 * MS).linear_x != 0.0


def test_the_untrusted_hold_brings_the_drone_back_on_navdata_odometry() -> None:
    """hover_xy holds x, y on the integrated navdata velocities (not on the map): drifting
    0.3 m/s forward for 1 s, the command tilts back; the map position does not enter."""
    from monoexplore.control import Waypoint

    clock, bus, comm, fusion, _states = _comm()
    comm.control.hold(Waypoint(10.0, 0.0, 1.2, 0.0), 0, hover_xy=True)

    def nav(t_ns: int, vx: float) -> None:
        clock.set_ns(t_ns)
        bus.publish("/drone/navdata", Navdata(Header(0, t_ns, "base_link"), 0, 0, 0, vx, 0, 0,
                                              1.2, 90.0, FlightState.HOVERING))

    for k in range(1, 201):  # 1 s at 200 Hz, drifting forward at 0.3 m/s
        nav(k * 5 * MS, 0.3)
    cmd = comm.control.tick(clock.now_ns())
    assert cmd.linear_x < -0.1 and abs(cmd.linear_y) < 1e-9  # back, against the drift
    fusion.xy = (-17.0, 3.0)  # a map jump changes nothing
    assert comm.control.tick(clock.now_ns()).linear_x == pytest.approx(cmd.linear_x)
    for k in range(201, 401):  # at rest, 0.3 m ahead of the anchor: still pulled back
        nav(k * 5 * MS, 0.0)
    assert comm.control.tick(clock.now_ns()).linear_x < 0.0


def test_losing_the_scale_mid_task_stops_the_task_and_counts_no_unscaled_flight() -> None:
    clock, bus, comm, fusion, _states = _comm()
    comm.sm.state = MissionState.MOVING
    from monoexplore.control import Waypoint
    from monoexplore.mission.tasks import WaypointSequence

    comm.executive.task = WaypointSequence([Waypoint(3.0, 0.0, 1.2, 0.0)],
                                           comm.cfg.control.target, 0.25, 0.14)
    _run(clock, bus, comm, 0.5)
    fusion.std = None
    _run(clock, bus, comm, 0.5, int(0.5e9))
    assert comm.sm.state is MissionState.SCALE_RECOVERY and comm.executive.task is None
    assert comm.executive.unscaled_flight_s <= 0.021  # at most the one tick that saw the loss
    assert comm.sm.history[-1][2] is MissionEvent.SCALE_UNTRUSTED


def test_hovering_on_poor_tracking_turns_on_the_spot_instead_of_waiting() -> None:
    clock, bus, comm, _fusion, _states = _comm()
    _run(clock, bus, comm, 3.0, quality="poor")
    assert comm.sm.state is MissionState.HOVERING  # not yet: poor for 3 s only
    _run(clock, bus, comm, 1.5, int(3e9), quality="poor")
    assert comm.sm.state is MissionState.MOVING and comm.executive.poor_turns == 1
    wps = comm.executive.task.waypoints
    assert {(w.x, w.y) for w in wps} == {(0.5, -0.3)}  # no translation
    assert wps[-1].yaw == pytest.approx(np.radians(45.0))


def test_an_alignment_that_teleports_the_held_drone_is_refused() -> None:
    rec = ScaleRecovery(ScaleRecoveryConfig(max_alignment_jump_m=1.0))
    rec.start(0, fstate(0, z=1.1))
    far = fstate(0, z=1.1)
    far.x[0] += 3.0  # the fused pose after a bad alignment: 3 m from where it held
    assert rec.implausible(fstate(0, z=1.1)) is None
    assert rec.implausible(far) == pytest.approx(3.0)
    rec.phase = ScalePhase.DONE
    rec.retry(5_000_000_000)
    assert rec.phase is ScalePhase.SETTLE and rec.anchor is not None
    assert rec.elapsed_s(5_000_000_000) == pytest.approx(5.0)  # the clock was kept


class _TurningFusion(_Fusion):
    """A filter whose yaw is whatever the held waypoint asks (a drone that turns at once)."""

    def __init__(self) -> None:
        super().__init__()
        self.yaw = 0.0
        self.tracking = TrackingQuality.GOOD

    def predicted(self, now_ns: int) -> FilterState:
        st = dataclasses.replace(super().predicted(now_ns), tracking=self.tracking)
        st.x[S.YAW] = self.yaw
        return st

    current = predicted


def _turn_comm(blind_wait_s: float = 20.0):
    from monoexplore.mission.communication import CommunicationNode

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    fusion = _TurningFusion()
    cfg = MissionConfig()
    cfg = dataclasses.replace(cfg, mission=dataclasses.replace(cfg.mission,
                                                               blind_wait_s=blind_wait_s))
    comm = CommunicationNode(bus, fusion, ControlNode(bus, fusion, PidController()), cfg)
    states: list[str] = []
    events: list[Event] = []
    bus.subscribe("/mission/state", lambda e: states.append(e.detail["to"]))
    bus.subscribe("/events", events.append)
    ex = comm.executive
    ex.sm.state, ex.started, ex._airborne_once = MissionState.HOVERING, True, True
    ex.took_off = comm._auto_sent = True
    ex.takeoff_ns = 0
    return clock, bus, comm, fusion, states, events


def _fly_turn(clock, bus, comm, fusion, seconds: float, t0: int, quality: str) -> int:
    """The drone's yaw follows the held waypoint (and the SLAM says ``quality``)."""

    def follow(_t: int) -> None:
        target = comm.control.pid.target
        if target is not None:
            fusion.yaw = target.yaw
        fusion.tracking = TrackingQuality(quality)  # the filter dead-reckons while lost

    return _run(clock, bus, comm, seconds, t0, quality, before=follow)


def _start_turn(clock, bus, comm, fusion) -> int:
    t = _fly_turn(clock, bus, comm, fusion, 4.5, 0, "poor")  # poor 4 s: a 45 deg poor turn
    assert comm.sm.state is MissionState.MOVING and comm.executive.task.is_turn
    return t


def test_a_turn_on_the_spot_that_loses_tracking_goes_on_blind_then_recovers() -> None:
    """Issue 11: plain walls all round lose tracking in every turn. The turn goes on (no
    translation), the drone then holds and excites vertically until the SLAM tracks again,
    and the mission carries on -- not the thesis's recovery back to the old view."""
    clock, bus, comm, fusion, states, events = _turn_comm()
    t = _start_turn(clock, bus, comm, fusion)
    t = _fly_turn(clock, bus, comm, fusion, 3.0, t, "lost")
    assert "ptam_tracking_lost" not in states
    assert comm.executive.blind_turns == 1
    assert fusion.yaw == pytest.approx(np.radians(45.0))  # the turn was finished
    assert comm.sm.state is MissionState.SCALE_RECOVERY  # holding, excited vertically
    _fly_turn(clock, bus, comm, fusion, 4.0, t, "good")
    assert comm.sm.state is MissionState.HOVERING
    ends = [e.detail for e in events if e.name == "blind_turn_end"]
    assert ends and ends[0]["regained"] is True and comm.executive.blind_turns_regained == 1
    assert not any(e.name == "look_failed" for e in events)


def test_a_blind_turn_still_lost_after_the_wait_falls_back_to_the_recovery() -> None:
    clock, bus, comm, fusion, states, events = _turn_comm(blind_wait_s=5.0)
    t = _start_turn(clock, bus, comm, fusion)
    _fly_turn(clock, bus, comm, fusion, 6.0, t, "lost")
    assert states[-2:] == ["ptam_tracking_lost", "ptam_tracking_recovering"]
    failed = [e.detail for e in events if e.name == "look_failed"]
    assert len(failed) == 1 and failed[0]["yaw"] == pytest.approx(np.radians(45.0))
    assert [e.detail["regained"] for e in events if e.name == "blind_turn_end"] == [False]


def test_blind_turns_off_restores_the_thesis_recovery() -> None:
    clock, bus, comm, fusion, states, _events = _turn_comm(blind_wait_s=0.0)
    t = _start_turn(clock, bus, comm, fusion)
    _fly_turn(clock, bus, comm, fusion, 0.5, t, "lost")
    assert "ptam_tracking_lost" in states and comm.executive.blind_turns == 0


def test_a_blind_turn_onto_a_new_map_that_never_gets_its_scale_goes_back() -> None:
    """The SLAM starts a map on the new view but its scale does not come: after
    ``blind_wait_s`` the thesis's recovery takes the drone back, it does not excite for the
    full scale-recovery timeout and land."""
    clock, bus, comm, fusion, states, events = _turn_comm(blind_wait_s=8.0)
    t = _start_turn(clock, bus, comm, fusion)
    t = _fly_turn(clock, bus, comm, fusion, 1.0, t, "lost")
    assert comm.sm.state is MissionState.SCALE_RECOVERY
    fusion.std = None  # a new map: tracked, never aligned
    t = _fly_turn(clock, bus, comm, fusion, 6.5, t, "good")
    assert comm.sm.state is MissionState.SCALE_RECOVERY  # 7.5 s of 8 s: still trying
    _fly_turn(clock, bus, comm, fusion, 1.0, t, "good")
    i = states.index("ptam_tracking_lost")  # the recovery, at 8 s
    assert states[i - 1:i + 2] == ["scale_recovery", "ptam_tracking_lost",
                                   "ptam_tracking_recovering"]
    assert "landing" not in states
    assert [e.detail["regained"] for e in events if e.name == "blind_turn_end"] == [False]


def test_a_rejected_alignment_puts_the_pose_back_where_the_drone_held() -> None:
    """gen-7 (training, 22 Dec): a rescale moved the held drone's pose 1.2-1.5 m, the
    alignment was rejected and the SLAM reset -- but the pose stayed where the rejected map
    had put it, and the error went on into the next map and a wall. Now it goes back."""
    clock, bus, comm, fusion, _states = _comm()
    seen = _events(bus)
    fusion.std = None  # no alignment: scale recovery, holding at (0.5, -0.3)
    t = _run(clock, bus, comm, 1.0)
    assert comm.sm.state is MissionState.SCALE_RECOVERY
    anchor = comm.executive.scale_recovery.anchor
    assert anchor is not None and (anchor.x, anchor.y) == (0.5, -0.3)
    fusion.std, fusion.xy = 0.03, (2.0, -0.3)  # trusted, but 1.5 m away from the hold
    _run(clock, bus, comm, 2.0, t)
    names = [e.name for e in seen]
    assert "alignment_rejected" in names and "slam_reset" in names
    assert fusion.relocated[0] == (0.5, -0.3, "alignment_rejected")
    assert comm.sm.state is MissionState.SCALE_RECOVERY  # excites again on a fresh map


def test_a_tracking_loss_recovery_waits_on_navdata_odometry() -> None:
    """Issue 14 (wind_drift, gen-1001): the emergency recovery's WAIT (at a candidate, for
    relocalisation) holds x, y where it began on the navdata odometry, not the firmware's
    hover alone (which a steady drift slid into a wall); its first HOVER stays the thesis's
    sudden hover (the firmware brakes hardest). Lost tracking with no good pose remembered:
    HOVER 1 s (zero sticks), FLY to where it was lost (there already), WAIT; a drift of
    0.3 m/s forward is answered by tilting back."""
    from monoexplore.control import Waypoint
    from monoexplore.mission.emergency import RecoveryPhase

    clock, bus, comm, _fusion, states = _comm()
    _run(clock, bus, comm, 1.0)
    t = clock.now_ns()
    _call(comm, t, lambda now: comm.executive._fire(MissionEvent.TRACKING_LOST, now))
    # -> PTAM_TRACKING_LOST -> RECOVERING
    assert comm.sm.state is MissionState.PTAM_TRACKING_RECOVERING
    seen: dict[RecoveryPhase, list[CmdVel]] = {}
    for k in range(1, 361):  # 1.8 s at 200 Hz, drifting forward at 0.3 m/s
        t += 5 * MS
        clock.set_ns(t)
        bus.publish("/drone/navdata", Navdata(Header(0, t, "base_link"), 0, 0, 0, 0.3, 0, 0,
                                              1.2, 90.0, FlightState.HOVERING))
        if k % 4 == 0:  # the camera still streams, the SLAM is lost on it
            bus.publish("/drone/image", Image(Header(0, t, "camera"), np.zeros((2, 2), np.uint8)))
            _good_frames(bus, t, "lost")
            comm.tick(t)
            seen.setdefault(comm.executive.recovery.phase, []).append(comm.control.tick(t))
    assert comm.sm.state is MissionState.PTAM_TRACKING_RECOVERING, states
    assert all(c == CmdVel() for c in seen[RecoveryPhase.HOVER][1:])  # the firmware's hover
    assert comm.executive.recovery.phase is RecoveryPhase.WAIT
    assert comm.control._hover_xy and comm.control.pid.target == Waypoint(
        *fstate().position, 0.0)  # held where the wait began
    assert seen[RecoveryPhase.WAIT][-1].linear_x < -0.1  # back, against the drift
