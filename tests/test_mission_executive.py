"""The mission executive (issue 12 item 5): a pure ``inputs -> actions`` state machine. These
tests drive it with no bus, no fusion and no control node -- data in, actions out -- and
check that the module cannot reach any of them."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np

from monoexplore.fusion.types import EstimatorMode, FilterState
from monoexplore.messages import (
    CmdVel,
    DroneState,
    Event,
    FlightState,
    Header,
    Navdata,
    SlamReport,
    SlamState,
    TrackingQuality,
)
from monoexplore.mission.commands import (
    GROUND_COMMAND,
    CommandRequest,
    CommandResult,
    CommandSource,
    DroneAction,
    DroneCommand,
    OperatorCommand,
)
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.events import TASK_FAILED
from monoexplore.mission.executive import (
    CheckAltitude,
    Hold,
    Hover,
    MissionExecutive,
    Publish,
    ReportStrategy,
    SendCmd,
    TickInputs,
)
from monoexplore.mission.state_machine import MissionState, MissionTransition

_S = MissionState
MS = 1_000_000
SRC = Path(__file__).resolve().parents[1] / "src" / "monoexplore" / "mission" / "executive.py"


def state(t_ns: int = 0, xy: tuple[float, float] = (1.0, 2.0), yaw: float = 0.3,
          tracking: TrackingQuality = TrackingQuality.GOOD, std: float | None = 0.02
          ) -> FilterState:
    x = np.zeros(10)
    x[:3] = (*xy, 1.2)
    x[8] = yaw  # S.YAW
    return FilterState(t_ns, x, np.eye(10), EstimatorMode.VISUAL, tracking, 1.0, 1.0, std,
                       0.0, 1.2)


def nav(t_ns: int, battery: float = 80.0, fs: FlightState = FlightState.HOVERING) -> Navdata:
    return Navdata(Header(0, t_ns, "base_link"), 0, 0, 0, 0, 0, 0, 1.2, battery, fs)


def inputs(t_ns: int, **kw: object) -> TickInputs:
    base: dict = dict(state=state(t_ns), nav=nav(t_ns), image_ok=True, nav_received=100,
                      nav_age_s=0.005, map_points=500)
    base.update(kw)
    return TickInputs(t_ns, **base)


def hovering(config: MissionConfig | None = None) -> MissionExecutive:
    """An executive after autoInit: airborne, started, HOVERING on a trusted map."""
    ex = MissionExecutive(config or MissionConfig())
    ex.sm.state, ex.took_off, ex.started, ex._airborne_once = _S.HOVERING, True, True, True
    ex.takeoff_ns, ex.cruise_z = 0, 1.2
    return ex


def status(t_ns: int, quality: TrackingQuality, map_id: int = 0) -> SlamReport:
    return SlamReport(Header(0, t_ns, "camera"), SlamState.TRACKING, quality, map_id, 100,
                      quality is not TrackingQuality.LOST)


def transitions(actions: list) -> list[tuple[str, str, str]]:
    out = []
    for a in actions:
        if isinstance(a, Publish) and a.topic == "/mission/state":
            t = MissionTransition.from_event(a.msg)
            out.append((t.old.value, t.new.value, t.event.value))
    return out


def test_the_executive_module_reaches_no_bus_node_or_simulator() -> None:
    """Its imports are data and decisions only: no bus, no node, no drone, no SLAM, no
    simulator, no station, no clock -- and it is built from a config alone."""
    tree = ast.parse(SRC.read_text())
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    forbidden = ("monoexplore.bus", "monoexplore.mission.nodes", "monoexplore.drone",
                 "monoexplore.sim", "monoexplore.slam", "monoexplore.station",
                 "monoexplore.clock", "monoexplore.mission.communication", "threading", "time")
    assert not [m for m in mods if m and m.startswith(forbidden)], mods
    import inspect

    assert list(inspect.signature(MissionExecutive).parameters) == ["config"]


def test_a_tracking_loss_while_hovering_answers_the_thesis_sudden_hover_and_recovery() -> None:
    """Fig. 4.7 / §5.3.1: lost_frames LOST frames in a row while HOVERING -> the sudden hover,
    PTAM_TRACKING_LOST -> PTAM_TRACKING_RECOVERING in one tick, the planner warned with the
    drone's state, the loss counted -- as actions, in that order."""
    ex = hovering()
    lost = ex.cfg.mission.lost_frames
    for k in range(lost):
        ex.on_status(status(k * 33 * MS, TrackingQuality.LOST))
    acts = ex.step(inputs(200 * MS, image_ok=True))
    assert transitions(acts) == [
        ("hovering", "ptam_tracking_lost", "tracking_lost"),
        ("ptam_tracking_lost", "ptam_tracking_recovering", "recovery_started")]
    kinds = [type(a) for a in acts]
    i_hover, i_warn = kinds.index(Hover), kinds.index(ReportStrategy)
    assert i_hover < i_warn  # the hover first, then the warning
    warn = acts[i_warn]
    assert isinstance(warn, ReportStrategy) and warn.state is DroneState.DRONE_AVOIDING
    assert ex.tracking_losses == 1 and ex.sm.state is _S.PTAM_TRACKING_RECOVERING
    # one LOST frame fewer is not a loss
    ex2 = hovering()
    for k in range(lost - 1):
        ex2.on_status(status(k * 33 * MS, TrackingQuality.LOST))
    assert transitions(ex2.step(inputs(200 * MS))) == []
    assert ex2.sm.state is _S.HOVERING


def test_no_frames_is_a_loss_once_airborne() -> None:
    """The camera stream not live (its liveness, a node's input) is a loss, and it zeroes the
    GOOD frames counted before it."""
    ex = hovering()
    for k in range(20):
        ex.on_status(status(k * 33 * MS, TrackingQuality.GOOD))
    acts = ex.step(inputs(1_000 * MS, image_ok=False))
    assert transitions(acts)[0] == ("hovering", "ptam_tracking_lost", "tracking_lost")
    assert ex._good == 0


def test_a_low_battery_lands_with_a_hover_then_the_drone_command() -> None:
    ex = hovering()
    reserve = ex.cfg.mission.battery_reserve_pct
    acts = ex.step(inputs(5_000 * MS, nav=nav(5_000 * MS, battery=reserve - 1)))
    assert transitions(acts) == [("hovering", "landing", "battery_low")]
    assert ex.stop_reason == "battery_reserve" and ex.sm.state is _S.LANDING
    drone = [DroneCommand.from_event(a.msg).action for a in acts
             if isinstance(a, Publish) and a.topic == "/events" and a.msg.name == "drone_command"]
    assert drone == [DroneAction.LAND]
    assert any(isinstance(a, Hover) for a in acts)
    # touchdown reported by navdata ends it
    acts = ex.step(inputs(6_000 * MS, nav=nav(6_000 * MS, battery=reserve - 1,
                                                   fs=FlightState.LANDED)))
    assert transitions(acts) == [("landing", "landed", "touchdown")]
    assert ex.step(inputs(7_000 * MS)) == []  # LANDED: nothing more, ever


def test_stale_navdata_lands_and_unreceived_navdata_does_not() -> None:
    limit = MissionConfig().mission.navdata_land_after_s
    ex = hovering()
    assert transitions(ex.step(inputs(MS, nav_age_s=limit * 0.5))) == []
    assert transitions(ex.step(inputs(2 * MS, nav_age_s=limit * 2))) == [
        ("hovering", "landing", "sensors_stale")]
    ex2 = hovering()
    assert transitions(ex2.step(inputs(MS, nav_received=0, nav_age_s=math.inf))) == []


def test_a_hover_on_a_good_map_asks_the_planner_after_the_altitude_check() -> None:
    """§5.3: before each planning step the SLAM height is checked against the altimeter,
    then the drone's state goes to the planner (carried out in that order: the report reads
    the checked pose)."""
    ex = hovering()
    for k in range(ex.cfg.mission.regained_frames):
        ex.on_status(status(k * 33 * MS, TrackingQuality.GOOD))
    acts = ex.step(inputs(1_000 * MS))
    kinds = [type(a) for a in acts]
    assert kinds == [CheckAltitude, ReportStrategy], kinds
    assert acts[1].state is DroneState.DRONE_HOVERING
    # no map points yet: no request (the planner would answer from an empty grid)
    ex2 = hovering()
    for k in range(ex2.cfg.mission.regained_frames):
        ex2.on_status(status(k * 33 * MS, TrackingQuality.GOOD))
    assert not any(isinstance(a, ReportStrategy) for a in ex2.step(inputs(MS, map_points=0)))


def test_the_operator_emergency_stops_at_once_and_is_answered() -> None:
    ex = hovering()
    req = CommandRequest(OperatorCommand.EMERGENCY, CommandSource.STATION)
    acts = ex.command(req, 7, inputs(3_000 * MS))
    assert transitions(acts) == [("hovering", "landing", "user_land")]
    assert SendCmd(CmdVel()) in acts  # zero sticks, not the PID
    drone = [DroneCommand.from_event(a.msg).action for a in acts
             if isinstance(a, Publish) and a.msg.name == "drone_command"]
    # LANDING's entry asks for the landing; the motor cut follows in the same answer, last
    assert drone == [DroneAction.LAND, DroneAction.EMERGENCY]
    result = CommandResult.from_event(acts[-1].msg)
    assert acts[-1].topic == GROUND_COMMAND and result.accepted and result.request_seq == 7
    assert ex.stop_reason == "operator_emergency"


def test_a_refused_command_changes_nothing_and_says_why() -> None:
    ex = MissionExecutive(MissionConfig())  # on the ground, no TAKEOFF yet
    acts = ex.command(CommandRequest(OperatorCommand.START, CommandSource.STATION), 1,
                      inputs(0))
    assert len(acts) == 1
    result = CommandResult.from_event(acts[0].msg)
    assert not result.accepted and result.reason and not ex.started


def test_a_task_timeout_marks_its_target_failed_and_abandons_it() -> None:
    """MOVING longer than task_timeout_s: ``task_failed`` for the goal (never asked again),
    then TASK_ABANDONED back to HOVERING, which holds where the drone is."""
    from monoexplore.control import Waypoint
    from monoexplore.mission.tasks import WaypointSequence

    ex = hovering()
    ex.sm.state, ex._entered_ns = _S.MOVING, 0
    ex.task = WaypointSequence([Waypoint(5.0, 2.0, 1.2, 0.3)], ex.cfg.control.target, 0.25,
                               0.14)
    t = int((ex.cfg.mission.task_timeout_s + 1) * 1e9)
    acts = ex.step(inputs(t))
    failed = [a.msg.detail for a in acts if isinstance(a, Publish) and a.topic == "/events"
              and a.msg.name == TASK_FAILED]
    assert failed == [{"x": 5.0, "y": 2.0}]
    assert transitions(acts) == [("moving", "hovering", "task_abandoned")]
    hold = [a for a in acts if isinstance(a, Hold)]
    assert hold and (hold[-1].target.x, hold[-1].target.y) == (1.0, 2.0)


def test_the_same_inputs_give_the_same_actions() -> None:
    """Deterministic: two executives fed the same sequence answer the same actions."""
    def run() -> list[str]:
        ex = hovering()
        out = []
        for k in range(60):
            t = k * 20 * MS
            q = TrackingQuality.LOST if 20 <= k < 30 else TrackingQuality.GOOD
            ex.on_status(status(t, q))
            ex.on_nav(nav(t))
            if k == 45:
                ex.on_event(Event(Header(0, t, "map"), "relocated", {}), t)
            out += [repr(a) for a in ex.step(inputs(t))]
        return out

    first = run()
    assert first and first == run()
