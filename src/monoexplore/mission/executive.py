"""The mission executive (thesis §4.2, §5.3.2, Fig. 4.7): the drone's mission state machine,
autoInit, the exploration tasks, the tracking-loss recovery, the scale recovery and the
landing, as decisions with no I/O. :class:`MissionExecutive` is told what arrived and, each
control tick, reads a :class:`TickInputs` snapshot (the fused estimate, the latest navdata and
planner path, the camera's and navdata's liveness); it answers with :data:`Action` values.
``communication_node`` (:mod:`.communication`) is the thin node around it: it subscribes,
builds the snapshot, and carries the actions out on the bus, the fusion and the control node.
docs/mission.md walks the tracking-loss chain through it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monoexplore.control import AutoInit, SlamStatus, StepStatus, Waypoint
from monoexplore.control.autoinit import HoldPosition, ResetSlam, SendCommand, Takeoff
from monoexplore.control.config import AltitudeCheckConfig
from monoexplore.fusion.types import FilterState, FusionEvent
from monoexplore.messages import (
    CmdVel,
    DroneState,
    Event,
    FlightState,
    Header,
    Navdata,
    Path,
    PoseStamped,
    Rotation,
    SlamReport,
    SlamState,
    Strategy,
    TrackingQuality,
)
from monoexplore.mission.commands import (
    GROUND_COMMAND,
    CommandRequest,
    CommandResult,
    DroneAction,
    DroneCommand,
    OperatorCommand,
    OperatorPhase,
    command_verdict,
    operator_phase,
)
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.consistency import PoseOdometryCheck
from monoexplore.mission.emergency import Recovery, RecoveryConfig, RecoveryPhase
from monoexplore.mission.events import (
    BLANK_VIEW_CONFLICT,
    BLIND_TURN,
    BLIND_TURN_END,
    LANDING_TO_FLOOR,
    LOOK_FAILED,
    NOTHING_TO_EXPLORE,
    POSE_INCONSISTENT_EVENT,
    SLAM_RESET,
    TASK_FAILED,
)
from monoexplore.mission.scale_recovery import ScalePhase, ScaleRecovery, scale_trusted
from monoexplore.mission.state_machine import (
    STOP_REASONS,
    STRATEGY_STATE,
    MissionEvent,
    MissionState,
    MissionStateMachine,
    MissionTransition,
)
from monoexplore.mission.tasks import WaypointSequence, task_waypoints, yaw_steps

_E, _S = MissionEvent, MissionState
#: fusion events after which the fused pose jumps by design: only our own relocation (a
#: rescale, a new map or a restored alignment must not move the drone's pose: see
#: mission/consistency.py)
_POSE_JUMPS = frozenset({FusionEvent.RELOCATED})
_ON_GROUND = (FlightState.LANDED, FlightState.CRASHED)


@dataclass(frozen=True, slots=True)
class TickInputs:
    """What the executive reads at one call, read by the node just before it."""

    now_ns: int
    state: FilterState  # the fused estimate now (``FusionNode.current``)
    nav: Navdata | None  # the latest navdata packet
    image_ok: bool  # the camera stream is live and on rate (``/drone/image`` liveness)
    nav_received: int = 0  # navdata packets received so far ...
    nav_age_s: float = math.inf  # ... and the age of the last one
    path: Path | None = None  # the planner's latest path (``/planner/path``)
    map_points: int = 0  # points in the latest metric map (``/slam/points``)
    predicted: FilterState | None = None  # when a command sent now acts (while initialising)


@dataclass(frozen=True, slots=True)
class Publish:
    """Publish ``msg`` on ``topic`` (events, transitions, drone commands, the target)."""

    topic: str
    msg: object


@dataclass(frozen=True, slots=True)
class Hold:
    """Fly to / hold ``target`` with the PID (``ControlNode.hold``)."""

    target: Waypoint
    climb: float | None = None  # replaces the PID's climb (the scale recovery's altimeter)
    hover_xy: bool = False  # x, y held on the navdata odometry, not the fused position


@dataclass(frozen=True, slots=True)
class Hover:
    """The firmware's hover: no target, the PID cleared (``ControlNode.hover``)."""


@dataclass(frozen=True, slots=True)
class SendCmd:
    """Send this velocity command as it is, no PID (autoInit's moves, the motor stop)."""

    cmd: CmdVel


@dataclass(frozen=True, slots=True)
class Relocate:
    """Move the fused x, y (and yaw) to the navdata odometry's answer (``FusionNode.relocate``)."""

    x: float
    y: float
    why: str
    yaw: float | None = None


@dataclass(frozen=True, slots=True)
class CheckAltitude:
    """The thesis's altitude check (§5.3) before a planning step (``FusionNode.check_altitude``)."""

    config: AltitudeCheckConfig


@dataclass(frozen=True, slots=True)
class ReportStrategy:
    """Tell the planner the drone's state on ``/planner/strategy``; the node fills in the
    estimate's pose and the altimeter's height when it carries this out (after any
    :class:`CheckAltitude` before it)."""

    seq: int
    stamp_ns: int
    state: DroneState


Action = Publish | Hold | Hover | SendCmd | Relocate | CheckAltitude | ReportStrategy


class MissionExecutive:
    """The mission's decisions (thesis Fig. 4.7, §5.3), with no I/O: it is told what arrived
    (:meth:`on_status`, :meth:`on_nav`, :meth:`on_strategy`, :meth:`on_event`,
    :meth:`command`) and, once per control tick, what the drone's estimate and sensors are
    (:class:`TickInputs`); it answers with :data:`Action` values for the node to carry out, in
    order. A tick is two pure steps, :meth:`guard` then :meth:`act`: a guard may relocate the
    estimate (the pose-consistency check), and the state behaviour after it must read the
    relocated pose, so when the guard answers with actions the node carries them out and
    reads the inputs again in between (:meth:`step` runs both on one set of inputs, for
    tests)."""

    def __init__(self, config: MissionConfig) -> None:
        self.cfg = config
        m = config.mission
        self.sm = MissionStateMachine()
        self.autoinit = AutoInit(config.control.autoinit)
        self.recovery = Recovery(RecoveryConfig(
            hover_s=m.recovery_hover_s, wait_s=m.recovery_wait_s, timeout_s=m.recovery_timeout_s,
            spacing_m=m.recovery_spacing_m))
        self.scale_recovery = ScaleRecovery(config.scale_recovery)
        self.scale_recoveries = 0
        self.reinits = 0  # new maps started in the air after a failed recovery
        self._init_ns: int | None = None  # the current (re-)initialisation began at
        self.unscaled_flight_s = 0.0  # flown toward a target while the scale was not trusted
        self.stop_reason: str | None = None  # why the mission ended (report.json)
        self._tick_ns: int | None = None
        self.task: WaypointSequence | None = None
        self.user_land = False
        self.tracking_losses = self.recoveries = 0
        self.takeoff_ns: int | None = None
        self.touchdown_ns: int | None = None
        self._good = self._lost = self._nothing = self._seq = 0
        self._proven_m2 = math.inf  # floor proven free on the last "nothing" answer's map
        self._slam_state = SlamState.INITIALISING
        self._map_id: int | None = None  # the SLAM's active map (its status)
        self._loss_map_id: int | None = None  # ... when the current recovery began
        self._answer: Strategy | None = None
        self._awaiting = False
        self._entered_ns = self._next_request_ns = 0
        self._hold: Waypoint | None = None
        self._airborne_once = False
        self.cruise_z: float | None = None  # set after autoInit: every task flies at it
        self.odometry_m = 0.0  # navdata ground-speed path length (a sensor, not the EKF)
        self._odom_at_loss = 0.0
        self._recovery_hold: Waypoint | None = None  # HOVER / WAIT of a recovery: held here
        self._nav_t: int | None = None
        self.took_off = self.started = False  # operator commands TAKEOFF / START accepted
        self.blank_view_stops = 0
        self._poor_since: int | None = None  # tracking not good (but not lost) since
        self.poor_turns = 0
        self._blind_since: int | None = None  # a turn went on blind at (see _blind_turn)
        self._blind_goal: Waypoint | None = None
        self.blind_turns = self.blind_turns_regained = 0
        self._map_contradicted = False  # the camera saw a plain surface where the map is free
        self._planner_active = False  # the exploration node answered once (see _may_request)
        # (ours, issue 11) the fused pose against the navdata odometry while flying on the map
        self.consistency = PoseOdometryCheck(config.consistency)
        self.pose_inconsistencies = 0
        self._trusted_ns: int | None = None  # last tick on a tracked map with a trusted scale
        self._floor_xy: tuple[float, float] | None = None  # last trusted pose over the floor
        self._land_goal: Waypoint | None = None  # flying there before the land command
        self._land_cmd_ns: int | None = None
        self._in: TickInputs | None = None  # the inputs of the call being answered
        self._actions: list[Action] = []

    # --- the calls ------------------------------------------------------------------------
    def step(self, inputs: TickInputs) -> list[Action]:
        """One control tick on one set of inputs: :meth:`guard` then :meth:`act` (nothing
        once LANDED: the mission is over)."""
        if self.sm.state is _S.LANDED:
            return []
        return self.guard(inputs) + self.act(inputs)

    def guard(self, inputs: TickInputs) -> list[Action]:
        """The checks that hold in every state (the emergency thread's): no frames is no
        tracking; the unscaled-flight count; battery, time limit, stale navdata, touchdown,
        the operator's landing; the pose against the navdata odometry."""
        self._begin(inputs)
        now_ns = inputs.now_ns
        if self._airborne_once and not inputs.image_ok:
            # (issue 12) no frames is no tracking: the GOOD frames in a row counted before a
            # camera stream stopped must not end the recovery of the loss it caused (they
            # did, at once: lost -> "regained" -> lost at every tick while the lens was
            # covered -- found by bench control flown on the mission loop)
            self._good = 0
        self._count_unscaled(now_ns)
        self._safety(now_ns)
        self._check_consistency(now_ns)
        return self._end()

    def act(self, inputs: TickInputs) -> list[Action]:
        """The current state's behaviour (after :meth:`guard`, on inputs read after its
        actions were carried out)."""
        self._begin(inputs)
        now_ns = inputs.now_ns
        if self.sm.state in (_S.HOVERING, _S.MOVING):
            self._note_floor(now_ns)
        if self._untrusted_too_long(now_ns):
            return self._end()
        handler = {_S.INITIALISING: self._initialising, _S.REINITIALISING: self._initialising,
                   _S.HOVERING: self._hovering,
                   _S.MOVING: self._moving, _S.PTAM_TRACKING_RECOVERING: self._recovering,
                   _S.SCALE_RECOVERY: self._rescaling,
                   _S.LANDING: self._landing}.get(self.sm.state)
        if handler is not None:
            handler(now_ns)
        return self._end()

    @property
    def _i(self) -> TickInputs:
        assert self._in is not None, "an executive call reads its inputs only while answering"
        return self._in

    def _begin(self, inputs: TickInputs) -> None:
        self._in, self._actions = inputs, []

    def _end(self) -> list[Action]:
        out, self._actions, self._in = self._actions, [], None
        return out

    # --- outputs (as actions) ---------------------------------------------------------------
    def _do(self, action: Action) -> None:
        self._actions.append(action)

    def _publish(self, topic: str, msg: object) -> None:
        self._do(Publish(topic, msg))

    def _header(self) -> Header:
        return Header(0, self._i.now_ns, "map")

    def _event(self, name: str, detail: dict | None = None) -> Event:
        return Event(self._header(), name, dict(detail or {}))

    def _hold_at(self, wp: Waypoint, climb: float | None = None, hover_xy: bool = False) -> None:
        self._do(Hold(wp, climb, hover_xy))

    def _send(self, cmd: CmdVel) -> None:
        self._do(SendCmd(cmd))

    def _relocate(self, x: float, y: float, why: str, yaw: float | None = None) -> None:
        self._do(Relocate(x, y, why, yaw))

    # --- what arrived (state updates only: answered at the next tick) ---------------------
    def on_status(self, s: SlamReport) -> None:
        """A SLAM frame's result (``/slam/status``): the GOOD / LOST counters."""
        self._slam_state = s.state
        self._map_id = s.map_id
        self._good = self._good + 1 if s.good else 0
        if self._good:
            self._poor_since = None
        elif self._poor_since is None:
            self._poor_since = s.header.stamp_ns
        self._lost = self._lost + 1 if s.quality is TrackingQuality.LOST else 0

    def on_nav(self, n: Navdata) -> None:
        """A navdata packet: the odometry and the pose-consistency check's input."""
        t = n.header.stamp_ns
        self.consistency.on_nav(t, n.vx_mps, n.vy_mps, n.yaw_rad)
        if self._nav_t is not None and t > self._nav_t and math.isfinite(n.vx_mps + n.vy_mps):
            self.odometry_m += math.hypot(n.vx_mps, n.vy_mps) * (t - self._nav_t) * 1e-9
        self._nav_t = t

    def on_strategy(self, s: Strategy) -> None:
        """The planner's answer (SENDING_ACTION) to the request the mission is awaiting."""
        if s.drone_state is DroneState.SENDING_ACTION and self._awaiting:
            self._answer, self._awaiting, self._planner_active = s, False, True

    def on_event(self, e: Event, now_ns: int) -> None:
        """An ``/events`` message: pose jumps, a blank view on a free map, nothing to explore."""
        if e.name in _POSE_JUMPS:  # the fused pose may jump here legitimately
            self.consistency.reset()
        if e.name == BLANK_VIEW_CONFLICT:
            self._map_contradicted = self.sm.state is _S.MOVING
        if e.name == NOTHING_TO_EXPLORE and self._awaiting:
            # the first answer comes from a planner that had integrated no view yet (the
            # exploration node starts on the first request): it does not count to landing
            self._awaiting, self._nothing = False, self._nothing + int(self._planner_active)
            self._proven_m2 = float(e.detail.get("proven_free_m2", math.inf))
            self._planner_active = True
            self._next_request_ns = now_ns + int(self.cfg.mission.nothing_wait_s * 1e9)

    # --- operator commands (mission/commands.py) -------------------------------------------
    @property
    def phase(self) -> OperatorPhase:
        return operator_phase(self.sm.state, self.took_off, self.started)

    def command(self, req: CommandRequest, seq: int, inputs: TickInputs) -> list[Action]:
        """An operator's request (header ``seq``): applied if :func:`command_verdict` accepts
        it, and answered with a :class:`CommandResult` on ``/ground/command`` in any case."""
        self._begin(inputs)
        why = req.reason or "not authorised" if not req.authorised else command_verdict(
            req.command, self.sm.state, self.took_off, self.started)
        if why is None:
            self._apply(req.command, inputs.now_ns)
        self._publish(GROUND_COMMAND, CommandResult(
            req.command, why is None, why or "", self.sm.state, self.phase, seq
        ).to_event(Header(seq, inputs.now_ns, "map")))
        return self._end()

    def _apply(self, cmd: OperatorCommand, now_ns: int) -> None:
        if cmd in (OperatorCommand.LAND, OperatorCommand.EMERGENCY) and self._left_floor():
            self._airborne_once = True  # e.g. still TAKING_OFF: LANDED only after touchdown
        if cmd is OperatorCommand.TAKEOFF:
            self.took_off = True
        elif cmd is OperatorCommand.START:
            self.started = True
        elif cmd is OperatorCommand.LAND:
            self.user_land = True  # the USER_LAND event on the next tick (outcome aborted)
        else:  # EMERGENCY: stop at once, cut the motors if they may be running, mission over
            self.user_land = True
            if self.sm.state is not _S.LANDED:
                self._fire(_E.USER_LAND, now_ns, emergency=True,
                           stop_reason="operator_emergency")
            self._send(CmdVel())  # all zeros, not the PID: no attempt to hold a pose
            if self.took_off:
                self._drone(DroneAction.EMERGENCY)

    def _may_request(self, now_ns: int) -> bool:
        """Ask the planner for a task only after START (operator or auto), while tracking. The
        first request activates the exploration node (it integrates views from then on), so it
        waits for a good map: ``regained_frames`` good frames in a row and a metric cloud.
        Otherwise a START given after a long hover, while tracking is poor, could end in
        ``nothing_retries`` answers from an empty grid and an immediate "complete" landing."""
        if not self.started or self._awaiting or now_ns < self._next_request_ns:
            return False
        if self._planner_active:
            return self._good > 0
        return self._good >= self.cfg.mission.regained_frames and self._i.map_points > 0

    def _left_floor(self) -> bool:
        nav = self._i.nav
        return self.took_off and nav is not None and nav.state not in _ON_GROUND

    def slam_status(self) -> SlamStatus:
        if self._slam_state is SlamState.INITIALISING:
            return SlamStatus.INITIALISING
        return SlamStatus.TRACKING if self._good > 0 else SlamStatus.LOST

    # --- outputs --------------------------------------------------------------------------
    def _strategy(self, state: DroneState, now_ns: int) -> None:
        """Tell the planner the drone's state (and, carried out, its pose)."""
        self._seq += 1
        self._do(ReportStrategy(self._seq, now_ns, state))

    def _fire(self, ev: MissionEvent, now_ns: int, **detail: object) -> bool:
        old = self.sm.state
        if not self.sm.fire(ev, now_ns):
            return False
        self._entered_ns = now_ns
        reason = None
        if self.sm.state in (_S.LANDING, _S.LANDED) and self.stop_reason is None:
            self.stop_reason = reason = str(detail.pop("stop_reason",
                                                       STOP_REASONS.get(ev, ev.value)))
        self._publish("/mission/state", MissionTransition(
            old, self.sm.state, ev, reason, detail).to_event(self._header()))
        self._enter(self.sm.state, now_ns)
        return True

    def _enter(self, state: MissionState, now_ns: int) -> None:
        if state is _S.HOVERING:
            self._forget_task()
            self._hold_here(now_ns)
        elif state is _S.PTAM_TRACKING_LOST:
            if self.task is not None:  # (ours) never send it to the same target again
                g = self.task.goal
                self._publish("/events", self._event(TASK_FAILED, {"x": g.x, "y": g.y}))
            self.task = None
            self._do(Hover())  # sudden hover, task forgotten (emergency thread)
            self.tracking_losses += 1
            self._strategy(DroneState.DRONE_AVOIDING, now_ns)  # warning with the pose
            self._fire(_E.RECOVERY_STARTED, now_ns)
        elif state is _S.PTAM_TRACKING_RECOVERING:
            self._odom_at_loss = self.odometry_m
            self._loss_map_id = self._map_id
            self._recovery_hold = None
            st = self._i.state
            self.recovery.start(now_ns, st.position, st.yaw)
        elif state is _S.SCALE_RECOVERY:
            self._forget_task()
            self.scale_recoveries += 1
            self.scale_recovery.start(now_ns, self._i.state, self.cruise_z)
        elif state is _S.LANDING:
            self._land_goal = self._floor_goal(now_ns)
            if self._land_goal is None:
                self._land_now(now_ns)
            else:
                g = self._land_goal
                self._hold_at(g)
                self._publish("/events", self._event(LANDING_TO_FLOOR, {
                    "x": round(g.x, 3), "y": round(g.y, 3),
                    "surface_m": round(float(self._i.state.ground_elevation_m),
                                       3)}))
        elif state is _S.LANDED:
            self.touchdown_ns = now_ns
            self._send(CmdVel())

    def _drone(self, action: DroneAction) -> None:
        """Ask the drone node for a take-off, a landing or a motor cut."""
        self._publish("/events", DroneCommand(action).to_event(self._header()))

    def _land_now(self, now_ns: int) -> None:
        self._land_goal, self._land_cmd_ns = None, now_ns
        self._do(Hover())
        self._drone(DroneAction.LAND)

    def _over_floor(self, st: FilterState) -> bool:
        return (st.altimeter_range_m is not None
                and abs(st.ground_elevation_m) <= self.cfg.mission.land_surface_m / 2)

    def _note_floor(self, now_ns: int) -> None:
        """Remember the last trusted pose where the altimeter saw the floor."""
        st = self._i.state
        if st.tracking_good and self.scale_ok(now_ns) and self._over_floor(st):
            self._floor_xy = (float(st.position[0]), float(st.position[1]))

    def _floor_goal(self, now_ns: int) -> Waypoint | None:
        """(ours, issue 11) Where to fly before landing: the last place over the floor, when
        the landing starts over a raised surface (a desk, a counter) on a trusted pose, that
        place is near and the reason leaves time (not stale navdata, not an emergency)."""
        m, st = self.cfg.mission, self._i.state
        if (not m.land_on_floor or self._floor_xy is None or not self._airborne_once
                or self.stop_reason in ("navdata_stale", "operator_emergency")
                or st.altimeter_range_m is None or st.ground_elevation_m <= m.land_surface_m
                or not (st.tracking_good and self.scale_ok(now_ns))):
            return None
        fx, fy = self._floor_xy
        if math.hypot(fx - st.position[0], fy - st.position[1]) > m.land_floor_max_m:
            return None
        return Waypoint(fx, fy, float(st.position[2]), st.yaw)

    def _forget_task(self) -> None:
        """No task, no request out, no answer pending."""
        self.task, self._awaiting, self._answer = None, False, None

    def _hold_here(self, now_ns: int) -> None:
        st = self._i.state
        self._hold = Waypoint(*st.position, st.yaw)
        self._hold_at(self._hold)

    def _untrusted_too_long(self, now_ns: int) -> bool:
        """(ours, issue 11) Recovery states that keep restarting each other without ever
        reaching a tracked map with a trusted scale for ``mission.untrusted_limit_s``: a new
        map in the air (or, past ``max_reinits``, a landing). True if it acted."""
        st = self._i.state
        if self.sm.state in (_S.INITIALISING, _S.REINITIALISING) or (
                st.tracking_good and self.scale_ok(now_ns)):
            self._trusted_ns = now_ns
            return False
        if self._trusted_ns is None or self.sm.state not in (
                _S.PTAM_TRACKING_RECOVERING, _S.SCALE_RECOVERY):
            return False
        gap = (now_ns - self._trusted_ns) * 1e-9
        if gap <= self.cfg.mission.untrusted_limit_s:
            return False
        self._trusted_ns = now_ns
        self._end_blind(now_ns, regained=False)
        failure = (_E.SCALE_RECOVERY_FAILED if self.sm.state is _S.SCALE_RECOVERY
                   else _E.RECOVERY_FAILED)
        if self.reinits >= self.cfg.mission.max_reinits:
            self._fire(failure, now_ns, untrusted_s=round(gap, 2),
                       stop_reason="untrusted_too_long")
        else:
            self._reinit_or(failure, now_ns, untrusted_s=round(gap, 2))
        return True

    def _check_consistency(self, now_ns: int) -> None:
        """(ours, issue 11) While the mission flies on the map (HOVERING, MOVING), the fused
        pose must move as the navdata odometry says (:mod:`.consistency`). When it does not,
        the SLAM is tracking the wrong thing: the task is dropped (its target marked, as for
        a tracking loss), the map is not flown on again -- a new one is started in the air
        (REINIT_STARTED, within ``mission.max_reinits``; the x, y hold is on navdata odometry
        until its scale is trusted) or the drone lands (POSE_INCONSISTENT, outcome lost)."""
        if self.sm.state not in (_S.HOVERING, _S.MOVING):
            self.consistency.reset()
            return
        st = self._i.state
        self.consistency.on_pose(now_ns, float(st.position[0]), float(st.position[1]),
                                 float(st.yaw))
        if not self.consistency.update(now_ns):
            return
        c = self.consistency
        detail = {"residual_m": round(float(c.last_residual or 0.0), 3),
                  "odometry_m": round(c.last_travel_m, 3),
                  "window_s": c.config.window_s}
        self.pose_inconsistencies += 1
        if c.last_yaw_dev_deg is not None:
            detail["yaw_deviation_deg"] = round(c.last_yaw_dev_deg, 1)
        expected, yaw = c.expected_xy(), c.expected_yaw()  # the odometry's and the gyro's
        if expected is not None:  # answer, from the last consistent pose
            detail["relocated_to"] = [round(expected[0], 3), round(expected[1], 3),
                                      None if yaw is None else round(yaw, 4)]
        self._publish("/events", self._event(POSE_INCONSISTENT_EVENT, detail))
        if expected is not None:
            self._relocate(*expected, POSE_INCONSISTENT_EVENT, yaw)
        if self.task is not None:  # never sent to that target through that view again
            g = self.task.goal
            self._publish("/events", self._event(TASK_FAILED, {"x": g.x, "y": g.y}))
        self.consistency.reset()
        self._reinit_or(_E.POSE_INCONSISTENT, now_ns, **detail)

    def scale_ok(self, now_ns: int) -> bool:
        """The fused map has a trusted metric scale (alignment + converged scale)."""
        st = self._i.state
        return scale_trusted(st, self.cfg.scale_recovery.max_relative_std)

    def _count_unscaled(self, now_ns: int) -> None:
        """``unscaled_flight_s``: time flying a task (MOVING) on a map without trusted scale."""
        last, self._tick_ns = self._tick_ns, now_ns
        if last is not None and self.sm.state is _S.MOVING and not self.scale_ok(now_ns):
            self.unscaled_flight_s += (now_ns - last) * 1e-9

    def _safety(self, now_ns: int) -> None:
        m, nav = self.cfg.mission, self._i.nav
        if self.sm.state is _S.LANDING:
            return
        if self.user_land:
            self._fire(_E.USER_LAND, now_ns)
        elif nav is not None and nav.battery_pct <= m.battery_reserve_pct:
            self._fire(_E.BATTERY_LOW, now_ns, battery_pct=nav.battery_pct)
        elif m.max_flight_time_s is not None and self.flight_time_s(now_ns) >= m.max_flight_time_s:
            self._fire(_E.TIME_LIMIT, now_ns)
        elif self.takeoff_ns is not None and self._nav_stale(now_ns):
            self._fire(_E.SENSORS_STALE, now_ns)
        elif self.takeoff_ns is not None and self._airborne_once and self._on_ground(nav):
            self._fire(_E.TOUCHDOWN, now_ns)

    def _on_ground(self, nav: Navdata | None) -> bool:
        return nav is not None and nav.state in _ON_GROUND

    def _nav_stale(self, now_ns: int) -> bool:
        return self._i.nav_received > 0 and (
            self._i.nav_age_s > self.cfg.mission.navdata_land_after_s)

    def flight_time_s(self, now_ns: int) -> float:
        if self.takeoff_ns is None:
            return 0.0
        end = self.touchdown_ns if self.touchdown_ns is not None else now_ns
        return (end - self.takeoff_ns) * 1e-9

    def _tracking_lost(self) -> bool:
        stale = not self._i.image_ok
        return self._lost >= self.cfg.mission.lost_frames or (stale and self._airborne_once)

    def _initialising(self, now_ns: int) -> None:
        if not self.took_off:  # on the ground, waiting for the operator's TAKEOFF
            return
        m = self.cfg.mission
        if self._init_ns is None:
            self._init_ns = now_ns
        predicted = self._i.predicted
        assert predicted is not None, "(re)initialising reads the predicted state"
        out = self.autoinit.update(now_ns, predicted, self.slam_status())
        for a in out.actions:
            if isinstance(a, Takeoff):
                self.takeoff_ns = self.takeoff_ns or now_ns
                self._drone(DroneAction.TAKEOFF)
            elif isinstance(a, ResetSlam):
                self._publish("/events", self._event(SLAM_RESET))
            elif isinstance(a, SendCommand):
                self._send(a.cmd)
            elif isinstance(a, HoldPosition):  # on a map without a trusted scale yet, x, y
                # are held on navdata odometry (a rescale can move the fused pose by metres)
                self._hold_at(a.target, hover_xy=not self.scale_ok(now_ns))
        nav = self._i.nav
        if nav is not None and nav.state in (FlightState.HOVERING, FlightState.FLYING):
            self._airborne_once = True
        reinit = self.sm.state is _S.REINITIALISING
        if out.status is StepStatus.DONE:
            if self.cruise_z is None:
                self.cruise_z = self.cfg.mission.cruise_height_m or float(
                    self._i.state.position[2])
            self._fire(_E.INIT_DONE, now_ns, attempts=self.autoinit.attempts)
        elif out.status is StepStatus.FAILED or (
                now_ns - self._init_ns) * 1e-9 > m.init_timeout_s:
            self._fire(_E.INIT_FAILED, now_ns, attempts=self.autoinit.attempts,
                       **({"stop_reason": "reinit_failed"} if reinit else {}))

    def _reinit_or(self, failure: MissionEvent, now_ns: int, **detail: object) -> None:
        """(ours) A recovery failed: start a new map in the air if the budget allows
        (``mission.max_reinits``), else ``failure`` (-> LANDING)."""
        if self.reinits >= self.cfg.mission.max_reinits:
            self._fire(failure, now_ns, **detail)
            return
        self.reinits += 1
        self._forget_task()
        self.autoinit = AutoInit(self.cfg.control.autoinit, airborne=True)
        self._init_ns = now_ns
        self._fire(_E.REINIT_STARTED, now_ns, after=failure.value, reinit=self.reinits, **detail)

    def _remember(self, now_ns: int) -> None:
        """A good-tracking pose for the emergency recovery to fly back to -- only on a map
        with a trusted scale: a pose on an unconverged map is not a place the EKF can find
        again (its next rescale moves everything by metres)."""
        st = self._i.state
        if self._good >= 1 and st.tracking_good and self.scale_ok(now_ns):
            self.recovery.remember(*st.position, st.yaw)

    def _hovering(self, now_ns: int) -> None:
        if self._tracking_lost():
            self._fire(_E.TRACKING_LOST, now_ns)
            return
        if self.started and not self.scale_ok(now_ns):
            self._fire_untrusted(now_ns)
            return
        self._remember(now_ns)
        if self._answer is None and self._poor_turn(now_ns):
            return
        if self._answer is not None:
            st = self._i.state
            m = self.cfg.mission
            path = self._i.path
            xy = (np.array([p.position[:2] for p in path.poses])
                  if path is not None and path.header.seq == self._answer.header.seq
                  and path.header.stamp_ns == self._answer.header.stamp_ns else None)
            wps = task_waypoints(st, self._answer, m.step_m, math.radians(m.yaw_step_deg), xy,
                                 self.cruise_z)
            self.task = self._sequence(wps)
            self._answer, self._nothing = None, 0
            goal = self.task.goal
            self._publish("/planner/target", PoseStamped(
                Header(self._seq, now_ns, "map"), (goal.x, goal.y, goal.z),
                (0.0, 0.0, math.sin(goal.yaw / 2), math.cos(goal.yaw / 2))))
            self._fire(_E.TASK_RECEIVED, now_ns)
            self._strategy(STRATEGY_STATE[_S.MOVING], now_ns)
            return
        if self._nothing >= self.cfg.mission.nothing_retries:
            if self._proven_m2 < self.cfg.mission.min_proven_free_m2:
                self._fire(_E.NOTHING_PROVEN, now_ns, proven_free_m2=round(self._proven_m2, 2))
            else:
                self._fire(_E.NOTHING_TO_EXPLORE, now_ns)
        elif self._may_request(now_ns):
            self._awaiting = True
            # thesis §5.3: before each planning step, SLAM height against the altimeter's
            self._do(CheckAltitude(self.cfg.control.altitude))
            self._strategy(DroneState.DRONE_HOVERING, now_ns)  # ask for the next action

    def _poor_turn(self, now_ns: int) -> bool:
        """(ours, issue 11) Tracking poor, not lost, for ``poor_turn_after_s`` while hovering:
        no request can be made, so turn on the spot by ``poor_turn_deg`` (no translation on a
        dead-reckoned pose) towards texture, instead of hovering on for minutes."""
        m = self.cfg.mission
        if (not self.started or self._poor_since is None or self._awaiting
                or (now_ns - self._poor_since) * 1e-9 < m.poor_turn_after_s):
            return False
        st = self._i.state
        yaw1 = st.yaw + math.radians(m.poor_turn_deg)
        self.task = self._sequence([Waypoint(*st.position, y) for y in yaw_steps(
            st.yaw, yaw1, Rotation.ANTICLOCKWISE, math.radians(m.yaw_step_deg))])
        self._poor_since, self.poor_turns = now_ns, self.poor_turns + 1
        self._fire(_E.TASK_RECEIVED, now_ns, poor_tracking_turn=True)
        return True

    def _sequence(self, wps: list[Waypoint]) -> WaypointSequence:
        m = self.cfg.mission
        return WaypointSequence(wps, self.cfg.control.target, m.pass_dist_m,
                                math.radians(m.pass_yaw_deg))

    def _fire_untrusted(self, now_ns: int) -> None:
        st = self._i.state
        self._fire(_E.SCALE_UNTRUSTED, now_ns, aligned=st.scale is not None,
                   scale_std=None if st.scale_std is None else round(float(st.scale_std), 4))

    def _blind_turn(self, now_ns: int) -> bool:
        """(ours, issue 11) Tracking lost during a turn on the spot: go on with the turn on
        the dead-reckoned pose (gyro yaw, optical-flow position hold; nothing is crossed),
        within ``mission.blind_wait_s``. True while that holds."""
        m = self.cfg.mission
        if m.blind_wait_s <= 0 or self.task is None or not self.task.is_turn:
            return False
        if self._blind_since is None:
            self._blind_since, self.blind_turns = now_ns, self.blind_turns + 1
            g = self._blind_goal = self.task.goal
            self._publish("/events", self._event(BLIND_TURN, {
                "x": g.x, "y": g.y, "yaw": round(g.yaw, 4)}))
        return not self._blind_over(now_ns)

    def _blind_over(self, now_ns: int) -> bool:
        """A blind turn began more than ``mission.blind_wait_s`` ago (False: none going on)."""
        return self._blind_since is not None and (
            (now_ns - self._blind_since) * 1e-9 > self.cfg.mission.blind_wait_s)

    def _end_blind(self, now_ns: int, regained: bool) -> None:
        if self._blind_since is None:
            return
        self._publish("/events", self._event(BLIND_TURN_END, {
            "regained": regained, "elapsed_s": round((now_ns - self._blind_since) * 1e-9, 2)}))
        if regained:
            self.blind_turns_regained += 1
        else:
            g = self._blind_goal
            assert g is not None
            self._publish("/events", self._event(LOOK_FAILED, {
                "x": g.x, "y": g.y, "yaw": g.yaw}))
        self._blind_since = None

    def _moving(self, now_ns: int) -> None:
        if self._tracking_lost() and not self._blind_turn(now_ns):
            self._end_blind(now_ns, regained=False)
            self._fire(_E.TRACKING_LOST, now_ns)
            return
        if not self.scale_ok(now_ns):  # never fly a target on a map without a metric scale
            self._fire_untrusted(now_ns)
            return
        self._remember(now_ns)
        assert self.task is not None
        st = self._i.state
        wp = self.task.update(st, now_ns)
        if self._blind_since is not None and self.task.turned(st):
            wp = None
        if wp is None and self._blind_since is not None and (
                self._good < self.cfg.mission.regained_frames):
            # the blind turn is done: hold and excite vertically until the SLAM tracks again
            # (relocalised, or a new map with its scale) -- or, lost too long, recover
            self._fire(_E.SCALE_UNTRUSTED, now_ns, blind_turn=True)
        elif wp is None:
            self._end_blind(now_ns, regained=True)
            self._fire(_E.TARGET_REACHED, now_ns)
        elif self._map_contradicted:  # a plain surface close ahead where the map was free
            self._map_contradicted = False
            self.blank_view_stops += 1
            self._fire(_E.TASK_ABANDONED, now_ns, blank_view=True)
        elif (now_ns - self._entered_ns) * 1e-9 > self.cfg.mission.task_timeout_s:
            g = self.task.goal  # (ours) unreachable in time: do not ask for it again
            self._publish("/events", self._event(TASK_FAILED, {"x": g.x, "y": g.y}))
            self._fire(_E.TASK_ABANDONED, now_ns)
        else:
            self._hold_at(wp)

    def _recovering(self, now_ns: int) -> None:
        st = self._i.state
        # (ours, issue 11) good tracking on the map that was lost, or on any map whose scale
        # is trusted (an old one relocalised into); on a new map the SLAM started meanwhile
        # only once the recovery has reached a candidate (its view, its heading): a new map
        # begun facing the plain wall that lost tracking "regained" at once and skipped the
        # flight back to the view that tracked (gen-16, training: 0.02 s "recoveries", then
        # 30-40 s of failed scale recovery on that map)
        regained = self._good >= self.cfg.mission.regained_frames and (
            self._map_id == self._loss_map_id or self.scale_ok(now_ns)
            or self.recovery.phase is RecoveryPhase.WAIT)
        wp = self.recovery.step(now_ns, st.position, st.yaw, regained)
        blind_m = self.odometry_m - self._odom_at_loss
        if blind_m > self.cfg.mission.max_blind_travel_m and not regained:
            self._fire(_E.RECOVERY_FAILED, now_ns, blind_travel_m=round(blind_m, 3),
                       stop_reason="blind_travel_limit")
        elif self.recovery.phase is RecoveryPhase.DONE:
            self.recoveries += 1
            self._fire(_E.TRACKING_REGAINED, now_ns)
        elif self.recovery.phase is RecoveryPhase.FAILED:
            self._reinit_or(_E.RECOVERY_FAILED, now_ns)
        elif self.recovery.phase is RecoveryPhase.WAIT:
            # (ours, issue 14) held where the wait began on the navdata odometry, not the
            # firmware's hover alone: under a steady drift (0.3 m/s2) the firmware hover slid
            # 2 m into a wall over a 25 s recovery, 10 contacts (wind_drift gen-1001, fault
            # matrix on 78eb6be) -- the lesson of the scale recovery's hold (hover_xy)
            if self._recovery_hold is None:
                self._recovery_hold = Waypoint(*st.position, st.yaw)
            self._hold_at(self._recovery_hold, hover_xy=True)
        elif wp is None:  # HOVER: the thesis's sudden hover, the firmware braking with its
            # whole tilt (an odometry hold there brakes with the PID's damping: a drone lost
            # while flying at an obstacle touched it 0.7 s later, airlab, fix validation)
            self._do(Hover())
        else:
            self._recovery_hold = None
            self._hold_at(wp)

    def _rescaling(self, now_ns: int) -> None:
        """SCALE_RECOVERY: hold and excite vertically until the scale is trusted (or land).
        After a blind turn, tracking may stay lost, but the whole of it must be done within
        ``mission.blind_wait_s``, and only good tracking again counts as recovered."""
        m = self.cfg.mission
        blind = self._blind_since is not None
        if (self._tracking_lost() and not blind) or self._blind_over(now_ns):
            # after a blind turn, lost or on a new map that is still not trusted: back to
            # the thesis's recovery (the old view, where the atlas can relocalise) rather
            # than 40 s of excitation and a landing (gen-2, training)
            self._end_blind(now_ns, regained=False)
            self._fire(_E.TRACKING_LOST, now_ns)
            return
        rec, st, nav = self.scale_recovery, self._i.state, self._i.nav
        alt = float(nav.altitude_m) if nav is not None and math.isfinite(nav.altitude_m) else None
        height = None if alt is None else alt + st.ground_elevation_m
        before = rec.phase
        trusted = self.scale_ok(now_ns) and (not blind or self._good >= m.regained_frames)
        wp = rec.step(now_ns, st, trusted, height)
        if rec.phase is not before:
            self._publish("/events", self._event("scale_recovery_step", {
                "phase": rec.phase.value, "moves": rec.moves,
                "elapsed_s": round(rec.elapsed_s(now_ns), 2)}))
        jump = rec.implausible(st) if rec.phase is ScalePhase.DONE else None
        if jump is not None:  # the new alignment teleports the drone: refuse it, new map
            self._publish("/events", self._event("alignment_rejected",
                                              {"jump_m": round(jump, 2)}))
            # (issue 11) and the pose goes back to where the odometry says (the drone held
            # there on it): gen-7, 1.2 m carried on to a wall. From the consistency anchor
            # when there is one (position and yaw), else the hold's own anchor.
            expected, yaw = self.consistency.expected_xy(), self.consistency.expected_yaw()
            if expected is not None:
                self._relocate(*expected, "alignment_rejected", yaw)
            elif rec.anchor is not None:
                self._relocate(rec.anchor.x, rec.anchor.y, "alignment_rejected",
                                     rec.anchor.yaw)
            self._publish("/events", self._event(SLAM_RESET, {"alignment_rejected": True}))
            rec.retry(now_ns)
            wp = rec.target()
        if rec.phase is ScalePhase.DONE:
            self._end_blind(now_ns, regained=True)
            self._fire(_E.SCALE_RECOVERED, now_ns, moves=rec.moves)
        elif rec.phase is ScalePhase.FAILED:
            self._end_blind(now_ns, regained=False)
            self._reinit_or(_E.SCALE_RECOVERY_FAILED, now_ns, moves=rec.moves)
        elif wp is not None:  # height on the altimeter, x, y on navdata odometry
            self._hold_at(wp, rec.climb(height), hover_xy=True)

    def _landing(self, now_ns: int) -> None:
        m = self.cfg.mission
        g = self._land_goal
        if g is not None and not self._on_ground(self._i.nav):  # over the floor first
            st = self._i.state
            there = (math.hypot(g.x - st.position[0], g.y - st.position[1]) <= 0.25
                     and self._over_floor(st))
            late = (now_ns - self._entered_ns) * 1e-9 > m.land_move_timeout_s
            if there or late or not st.tracking_good:
                self._land_now(now_ns)
            return
        t0 = self._land_cmd_ns if self._land_cmd_ns is not None else self._entered_ns
        timeout = (now_ns - t0) * 1e-9 > m.landing_timeout_s
        if self._on_ground(self._i.nav) or timeout or not self._airborne_once:
            self._fire(_E.TOUCHDOWN, now_ns, timeout=bool(timeout))
