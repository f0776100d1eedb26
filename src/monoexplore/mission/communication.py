"""``communication_node`` (thesis §4.2, §5.3.2): the thin node around the mission executive
(:mod:`.executive`). It subscribes to what the executive is told about, reads the inputs it
decides on once per control tick, and carries out the actions it answers with: publications
on the bus, the control node's targets, the fusion's relocation and altitude check."""

from __future__ import annotations

import math

from monoexplore.bus import Bus, Latest, Liveness
from monoexplore.messages import Direction, Event, Header, Navdata, Rotation, Strategy
from monoexplore.mission.commands import (
    GROUND_COMMAND,
    REQUEST,
    CommandRequest,
    CommandSource,
    OperatorCommand,
    OperatorPhase,
)
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.executive import (
    Action,
    CheckAltitude,
    Hold,
    Hover,
    MissionExecutive,
    Publish,
    Relocate,
    ReportStrategy,
    SendCmd,
    TickInputs,
)
from monoexplore.mission.nodes import ControlNode, FusionNode
from monoexplore.mission.state_machine import MissionState, MissionStateMachine

_INITIALISING = (MissionState.INITIALISING, MissionState.REINITIALISING)


class CommunicationNode:
    """``auto_start`` True (``monoexplore explore``): take off and start exploring at once
    (the node sends itself TAKEOFF + START on the first tick); False (the ground station):
    wait on the ground for the operator's TAKEOFF, then hover after autoInit until START.
    The decisions and their bookkeeping are ``self.executive``'s."""

    def __init__(self, bus: Bus, fusion: FusionNode, control: ControlNode,
                 config: MissionConfig, auto_start: bool = True) -> None:
        self.bus, self.fusion, self.control, self.cfg = bus, fusion, control, config
        self.executive = MissionExecutive(config)
        self.nav: Latest = bus.subscribe_latest("/drone/navdata")
        self.path: Latest = bus.subscribe_latest("/planner/path")
        self.points: Latest = bus.subscribe_latest("/slam/points")  # the metric map (gate)
        self.image_live = Liveness(bus, ["/drone/image"])
        self.nav_live = Liveness(bus, ["/drone/navdata"])
        self.auto_start, self._auto_sent = auto_start, False
        self._cmd_seq = 0
        ex = self.executive
        bus.subscribe(GROUND_COMMAND, self._on_command)
        bus.subscribe("/drone/navdata", ex.on_nav)
        bus.subscribe("/slam/status", ex.on_status)
        bus.subscribe("/planner/strategy", ex.on_strategy)
        bus.subscribe("/events", self._on_event)

    @property
    def sm(self) -> MissionStateMachine:
        return self.executive.sm

    @property
    def phase(self) -> OperatorPhase:
        return self.executive.phase

    # --- inputs ---------------------------------------------------------------------------
    def _on_event(self, e: Event) -> None:
        self.executive.on_event(e, self.bus.clock.now_ns())

    def request(self, cmd: OperatorCommand, source: CommandSource, **kw: object) -> None:
        """Publish an operator command on /ground/command (logged); handled in the callback."""
        self._cmd_seq += 1
        header = Header(self._cmd_seq, self.bus.clock.now_ns(), "map")
        self.bus.publish(GROUND_COMMAND, CommandRequest(cmd, source, **kw).to_event(header))

    def _on_command(self, e: Event) -> None:
        if e.name != REQUEST:
            return
        now = self.bus.clock.now_ns()
        self._carry_out(self.executive.command(CommandRequest.from_event(e), e.header.seq,
                                               self.inputs(now)), now)

    def inputs(self, now_ns: int) -> TickInputs:
        """What the executive decides on now (the estimate, the latest messages, liveness)."""
        nav = self.nav_live.check(now_ns).inputs["/drone/navdata"]
        cloud = self.points.msg
        return TickInputs(
            now_ns, self.fusion.current(now_ns), self.nav.msg, self.image_live.check().ok,
            nav.received, nav.age_s, self.path.msg,
            0 if cloud is None else len(cloud.points),
            self.fusion.predicted(now_ns) if self.executive.sm.state in _INITIALISING
            else None)

    # --- the step -------------------------------------------------------------------------
    def tick(self, now_ns: int) -> MissionState:
        ex = self.executive
        if ex.sm.state is MissionState.LANDED:
            return ex.sm.state
        if self.auto_start and not self._auto_sent:
            self._auto_sent = True
            self.request(OperatorCommand.TAKEOFF, CommandSource.AUTO)
            self.request(OperatorCommand.START, CommandSource.AUTO)
        inputs = self.inputs(now_ns)
        guarded = ex.guard(inputs)
        if guarded:  # carried out, then read again: a guard may have relocated the estimate
            self._carry_out(guarded, now_ns)
            inputs = self.inputs(now_ns)
        self._carry_out(ex.act(inputs), now_ns)
        return ex.sm.state

    def _carry_out(self, actions: list[Action], now_ns: int) -> None:
        for a in actions:
            if isinstance(a, Publish):
                self.bus.publish(a.topic, a.msg)
            elif isinstance(a, Hold):
                self.control.hold(a.target, now_ns, a.climb, hover_xy=a.hover_xy)
            elif isinstance(a, Hover):
                self.control.hover()
            elif isinstance(a, SendCmd):
                self.control.send(a.cmd)
            elif isinstance(a, Relocate):
                self.fusion.relocate(a.x, a.y, a.why, a.yaw)
            elif isinstance(a, CheckAltitude):
                self.fusion.check_altitude(a.config)
            elif isinstance(a, ReportStrategy):
                self._report_strategy(a)
            else:  # pragma: no cover - the Action union is closed
                raise TypeError(f"unknown mission action {a!r}")

    def _report_strategy(self, a: ReportStrategy) -> None:
        st = self.fusion.current(a.stamp_ns)
        p = st.position
        nav: Navdata | None = self.nav.msg
        alt = float(nav.altitude_m) if nav is not None else float(p[2])
        self.bus.publish("/planner/strategy", Strategy(
            Header(a.seq, a.stamp_ns, "map"), a.state, float(p[0]), float(p[1]), float(p[2]),
            st.yaw, alt, Direction.FORWARD, round(math.degrees(st.yaw)), Rotation.CLOCKWISE))
