"""Operator commands (thesis §5.4: TakeOff / Start / Land / Emergency-Reset) as ONE interface.

The ground station's buttons, the CLI's Ctrl-C landing and the auto-started ``explore`` flow
all publish a :class:`CommandRequest` on ``/ground/command`` (a logged topic, so every command
-- accepted or refused -- is in the recording); the communication node decides and answers
with a :class:`CommandResult` on the same topic. Both travel as ``Event`` messages (a type the
recorder already maps to ROS 2), converted with ``to_event`` / ``from_event``.

Acceptance rules (applied by ``MissionExecutive.command``; see :func:`command_verdict`):

| command | accepted when | effect |
|---|---|---|
| TAKEOFF | still on the ground, no take-off yet | autoInit runs: take off, initialise, hover |
| START | taken off, not started, not landing | after autoInit: ask the planner (exploring) |
| LAND | the mission is not over | land (like Ctrl-C before: outcome ``aborted``) |
| EMERGENCY | always | stop at once, cut the motors if airborne, mission over |
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from monoexplore.errors import MonoexploreError
from monoexplore.messages import Event, Header
from monoexplore.mission.events import DRONE_COMMAND
from monoexplore.mission.state_machine import MissionState

GROUND_COMMAND = "/ground/command"
REQUEST, RESULT = "operator_command", "command_result"


class OperatorCommand(enum.Enum):
    TAKEOFF = "takeoff"
    START = "start"
    LAND = "land"
    EMERGENCY = "emergency"


class CommandSource(enum.Enum):
    STATION = "station"  # a ground-station client
    CLI = "cli"  # the command line (Ctrl-C / SIGTERM landing)
    AUTO = "auto"  # the auto-started explore flow (take off and start at once)


class OperatorPhase(enum.Enum):
    """What the operator sees: the mission state plus whether take-off / start were given."""

    ON_GROUND = "on_ground"  # waiting for TakeOff
    INITIALISING = "initialising"  # taking off + autoInit
    READY = "ready"  # hovering, waiting for Start
    EXPLORING = "exploring"  # hovering / moving between tasks
    RECOVERING = "recovering"  # SLAM lost: the emergency behaviour
    LANDING = "landing"
    LANDED = "landed"


class DroneAction(enum.Enum):
    """What the communication node asks of the drone itself (the drone node carries it out)."""

    TAKEOFF = "takeoff"
    LAND = "land"
    EMERGENCY = "emergency"  # cut the motors at once


@dataclass(frozen=True)
class DroneCommand:
    """``drone_command`` on ``/events`` (issue 12: typed at both ends; an ``Event`` on the
    wire, ``detail = {"action": ...}`` as recordings have always had it)."""

    action: DroneAction

    def to_event(self, header: Header) -> Event:
        return Event(header, DRONE_COMMAND, {"action": self.action.value})

    @classmethod
    def from_event(cls, e: Event) -> DroneCommand:
        """The command carried by ``e``; ``MonoexploreError`` naming it if malformed."""
        try:
            return cls(DroneAction(e.detail["action"]))
        except (KeyError, ValueError) as exc:
            raise MonoexploreError(f"/events: malformed {DRONE_COMMAND} {e.detail!r} "
                                   f"({exc})") from None


@dataclass(frozen=True)
class CommandRequest:
    """One operator command. ``authorised`` False = refused before it reached the drone (no
    session token); ``reason`` says why."""

    command: OperatorCommand
    source: CommandSource
    authorised: bool = True
    client: str = ""
    reason: str = ""

    def to_event(self, header: Header) -> Event:
        return Event(header, REQUEST, {
            "command": self.command.value, "source": self.source.value,
            "authorised": self.authorised, "client": self.client, "reason": self.reason})

    @classmethod
    def from_event(cls, e: Event) -> CommandRequest:
        """The request carried by ``e``; ``MonoexploreError`` naming the field if malformed."""
        d = e.detail
        try:
            return cls(OperatorCommand(d["command"]), CommandSource(d["source"]),
                       bool(d.get("authorised", True)), str(d.get("client", "")),
                       str(d.get("reason", "")))
        except (KeyError, ValueError) as exc:
            raise MonoexploreError(f"{GROUND_COMMAND}: malformed command {d!r} ({exc})") from None


@dataclass(frozen=True)
class CommandResult:
    """The communication node's answer to the request with header ``request_seq``."""

    command: OperatorCommand
    accepted: bool
    reason: str
    state: MissionState
    phase: OperatorPhase
    request_seq: int

    def to_event(self, header: Header) -> Event:
        return Event(header, RESULT, {
            "command": self.command.value, "accepted": self.accepted, "reason": self.reason,
            "state": self.state.value, "phase": self.phase.value,
            "request_seq": self.request_seq})

    @classmethod
    def from_event(cls, e: Event) -> CommandResult:
        d = e.detail
        try:
            return cls(OperatorCommand(d["command"]), bool(d["accepted"]), str(d["reason"]),
                       MissionState(d["state"]), OperatorPhase(d["phase"]),
                       int(d["request_seq"]))
        except (KeyError, ValueError) as exc:
            raise MonoexploreError(f"{GROUND_COMMAND}: malformed result {d!r} ({exc})") from None


_S = MissionState
_PHASE = {_S.PTAM_TRACKING_LOST: OperatorPhase.RECOVERING,
          _S.PTAM_TRACKING_RECOVERING: OperatorPhase.RECOVERING,
          _S.SCALE_RECOVERY: OperatorPhase.RECOVERING,
          _S.REINITIALISING: OperatorPhase.RECOVERING,
          _S.LANDING: OperatorPhase.LANDING, _S.LANDED: OperatorPhase.LANDED,
          _S.MOVING: OperatorPhase.EXPLORING}


def operator_phase(state: MissionState, took_off: bool, started: bool) -> OperatorPhase:
    """The operator's view of ``state`` (thesis §5.4: taking off, flying, landing ...)."""
    if state in _PHASE:
        return _PHASE[state]
    if state is _S.INITIALISING:
        return OperatorPhase.INITIALISING if took_off else OperatorPhase.ON_GROUND
    return OperatorPhase.EXPLORING if started else OperatorPhase.READY


def command_verdict(cmd: OperatorCommand, state: MissionState, took_off: bool,
                    started: bool) -> str | None:
    """None if ``cmd`` is accepted in this situation, else why not (the table above)."""
    if cmd is OperatorCommand.EMERGENCY:
        return None
    if state is _S.LANDED:
        return "the mission is over (landed)"
    if cmd is OperatorCommand.TAKEOFF:
        return "already taken off" if took_off else None
    if cmd is OperatorCommand.START:
        if not took_off:
            return "take off first"
        if started:
            return "already exploring"
        return "landing" if state is _S.LANDING else None
    return None  # LAND: always until landed (before take-off it ends the mission)
