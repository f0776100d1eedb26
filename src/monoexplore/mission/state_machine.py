"""The drone's mission states (thesis Fig. 4.7) as an explicit transition table.

Take-off and initialisation -> HOVERING -> (task) MOVING -> (target reached) HOVERING ...; a
SLAM loss in HOVERING or MOVING -> PTAM_TRACKING_LOST (warning with the pose, the place marked
not explorable, task cancelled) -> PTAM_TRACKING_RECOVERING (the emergency thread) ->
HOVERING. A map without a trusted metric scale (after a SLAM map reset, or a scale that
stops converging) sends HOVERING or MOVING to SCALE_RECOVERY (hold, vertical excitation) ->
HOVERING, or LANDING when it fails in bounded time. (ours) A failed tracking or scale recovery
may first re-initialise in the air (REINITIALISING: SLAM reset, autoInit without take-off,
turning to another view between attempts; a bounded number per mission) -> HOVERING, or
LANDING when that fails too. Landing when nothing is left to explore,
at the battery reserve, at the time limit, on the user's command, when initialisation or
recovery fails, or when the sensors go stale.
Any (state, event) pair not in :data:`TRANSITIONS` is refused and changes nothing.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from monoexplore.errors import MonoexploreError
from monoexplore.messages import DroneState, Event, Header


class MissionState(enum.Enum):
    INITIALISING = "initialising"  # take-off + autoInit (PTAM initialisation, scale)
    HOVERING = "hovering"  # waiting for a task from the exploration manager
    MOVING = "moving"  # flying a task
    PTAM_TRACKING_LOST = "ptam_tracking_lost"
    PTAM_TRACKING_RECOVERING = "ptam_tracking_recovering"
    SCALE_RECOVERY = "scale_recovery"  # (ours) no trusted metric scale: hold, excite, or land
    REINITIALISING = "reinitialising"  # (ours) a new map in the air: autoInit, no take-off
    LANDING = "landing"
    LANDED = "landed"  # final


class MissionEvent(enum.Enum):
    INIT_DONE = "init_done"
    INIT_FAILED = "init_failed"
    TASK_RECEIVED = "task_received"
    TARGET_REACHED = "target_reached"
    TASK_ABANDONED = "task_abandoned"  # timeout: hover and ask again
    TRACKING_LOST = "tracking_lost"
    RECOVERY_STARTED = "recovery_started"
    TRACKING_REGAINED = "tracking_regained"
    RECOVERY_FAILED = "recovery_failed"
    NOTHING_TO_EXPLORE = "nothing_to_explore"
    NOTHING_PROVEN = "nothing_proven"  # (ours) no target, but the map proved ~no floor free
    BATTERY_LOW = "battery_low"
    TIME_LIMIT = "time_limit"
    USER_LAND = "user_land"
    SENSORS_STALE = "sensors_stale"
    TOUCHDOWN = "touchdown"
    SCALE_UNTRUSTED = "scale_untrusted"  # (ours) the map lost its metric scale / alignment
    SCALE_RECOVERED = "scale_recovered"
    SCALE_RECOVERY_FAILED = "scale_recovery_failed"
    REINIT_STARTED = "reinit_started"  # (ours) a failed recovery starts a new map in the air
    POSE_INCONSISTENT = "pose_inconsistent"  # (ours) fused pose vs navdata odometry: land


class LandingReason(enum.Enum):
    """Why the mission ended; maps 1:1 to the report's outcome (crashes come from the drone)."""

    COMPLETE = "complete"
    BATTERY = "battery"
    TIME_LIMIT = "time_limit"
    LOST = "lost"
    ABORTED = "aborted"


_S, _E = MissionState, MissionEvent
_FLYING = (_S.INITIALISING, _S.HOVERING, _S.MOVING, _S.PTAM_TRACKING_LOST,
           _S.PTAM_TRACKING_RECOVERING, _S.SCALE_RECOVERY, _S.REINITIALISING)

_TABLE: dict[tuple[MissionState, MissionEvent], MissionState] = {
    (_S.INITIALISING, _E.INIT_DONE): _S.HOVERING,
    (_S.INITIALISING, _E.INIT_FAILED): _S.LANDING,
    (_S.HOVERING, _E.TASK_RECEIVED): _S.MOVING,
    (_S.HOVERING, _E.NOTHING_TO_EXPLORE): _S.LANDING,
    (_S.HOVERING, _E.NOTHING_PROVEN): _S.LANDING,
    (_S.MOVING, _E.TARGET_REACHED): _S.HOVERING,
    (_S.MOVING, _E.TASK_ABANDONED): _S.HOVERING,
    (_S.HOVERING, _E.TRACKING_LOST): _S.PTAM_TRACKING_LOST,
    (_S.MOVING, _E.TRACKING_LOST): _S.PTAM_TRACKING_LOST,
    (_S.PTAM_TRACKING_LOST, _E.RECOVERY_STARTED): _S.PTAM_TRACKING_RECOVERING,
    (_S.PTAM_TRACKING_RECOVERING, _E.TRACKING_REGAINED): _S.HOVERING,
    (_S.PTAM_TRACKING_RECOVERING, _E.RECOVERY_FAILED): _S.LANDING,
    (_S.LANDING, _E.TOUCHDOWN): _S.LANDED,
    (_S.HOVERING, _E.SCALE_UNTRUSTED): _S.SCALE_RECOVERY,
    (_S.MOVING, _E.SCALE_UNTRUSTED): _S.SCALE_RECOVERY,
    (_S.SCALE_RECOVERY, _E.SCALE_RECOVERED): _S.HOVERING,
    (_S.SCALE_RECOVERY, _E.SCALE_RECOVERY_FAILED): _S.LANDING,
    (_S.SCALE_RECOVERY, _E.TRACKING_LOST): _S.PTAM_TRACKING_LOST,
    (_S.PTAM_TRACKING_RECOVERING, _E.REINIT_STARTED): _S.REINITIALISING,
    (_S.SCALE_RECOVERY, _E.REINIT_STARTED): _S.REINITIALISING,
    # (ours, issue 11) the fused pose parted from the navdata odometry: a new map, or land
    (_S.HOVERING, _E.REINIT_STARTED): _S.REINITIALISING,
    (_S.MOVING, _E.REINIT_STARTED): _S.REINITIALISING,
    (_S.HOVERING, _E.POSE_INCONSISTENT): _S.LANDING,
    (_S.MOVING, _E.POSE_INCONSISTENT): _S.LANDING,
    (_S.REINITIALISING, _E.INIT_DONE): _S.HOVERING,
    (_S.REINITIALISING, _E.INIT_FAILED): _S.LANDING,
}
for _state in _FLYING:
    for _event in (_E.BATTERY_LOW, _E.TIME_LIMIT, _E.USER_LAND, _E.SENSORS_STALE):
        _TABLE[(_state, _event)] = _S.LANDING
    _TABLE[(_state, _E.TOUCHDOWN)] = _S.LANDED  # e.g. a forced landing by the firmware

TRANSITIONS: Mapping[tuple[MissionState, MissionEvent], MissionState] = MappingProxyType(_TABLE)

#: the reason recorded when an event starts the landing
LANDING_REASONS: Mapping[MissionEvent, LandingReason] = MappingProxyType({
    _E.NOTHING_TO_EXPLORE: LandingReason.COMPLETE,
    # nothing to fly to on a map that proved (almost) no floor free is not a finished room:
    # the drone could not see it (issue 11: "complete means what it says")
    _E.NOTHING_PROVEN: LandingReason.LOST,
    _E.BATTERY_LOW: LandingReason.BATTERY,
    _E.TIME_LIMIT: LandingReason.TIME_LIMIT,
    _E.USER_LAND: LandingReason.ABORTED,
    _E.INIT_FAILED: LandingReason.LOST,
    _E.RECOVERY_FAILED: LandingReason.LOST,
    _E.SENSORS_STALE: LandingReason.LOST,
    _E.SCALE_RECOVERY_FAILED: LandingReason.LOST,
    _E.POSE_INCONSISTENT: LandingReason.LOST,
    _E.TOUCHDOWN: LandingReason.BATTERY,  # touchdown while flying: the firmware's forced landing
})

#: ``report.json``'s ``stop_reason`` for the event that started the landing (more specific
#: than the outcome; a handler may name a finer reason, e.g. ``blind_travel_limit``)
STOP_REASONS: Mapping[MissionEvent, str] = MappingProxyType({
    _E.NOTHING_TO_EXPLORE: "no_reachable_frontier",
    _E.NOTHING_PROVEN: "nothing_proven_free",
    _E.BATTERY_LOW: "battery_reserve",
    _E.TIME_LIMIT: "time_limit",
    _E.USER_LAND: "operator_land",
    _E.INIT_FAILED: "init_failed",
    _E.RECOVERY_FAILED: "tracking_recovery_failed",
    _E.SENSORS_STALE: "navdata_stale",
    _E.SCALE_RECOVERY_FAILED: "scale_recovery_failed",
    _E.POSE_INCONSISTENT: "pose_inconsistent",
    _E.TOUCHDOWN: "touchdown_while_flying",
})

#: thesis §5.3.2: the ``Strategy.drone_state`` the communication node publishes in each state
STRATEGY_STATE: Mapping[MissionState, DroneState] = MappingProxyType({
    _S.HOVERING: DroneState.DRONE_HOVERING,
    _S.MOVING: DroneState.DRONE_MOVING,
    _S.PTAM_TRACKING_LOST: DroneState.DRONE_AVOIDING,
    _S.PTAM_TRACKING_RECOVERING: DroneState.DRONE_AVOIDING,
})


def next_state(state: MissionState, event: MissionEvent) -> MissionState | None:
    """The transition for ``(state, event)``, or None if the table refuses it."""
    return TRANSITIONS.get((state, event))


class MissionStateMachine:
    """Holds the state, applies events through the table, remembers why it landed."""

    def __init__(self) -> None:
        self.state = MissionState.INITIALISING
        self.reason: LandingReason | None = None
        self.history: list[tuple[int, MissionState, MissionEvent, MissionState]] = []

    def fire(self, event: MissionEvent, stamp_ns: int = 0) -> bool:
        """Apply ``event``; True if the state changed (refused pairs change nothing)."""
        new = next_state(self.state, event)
        if new is None:
            return False
        if new is MissionState.LANDING or (new is MissionState.LANDED
                                           and self.reason is None):
            self.reason = self.reason or LANDING_REASONS.get(event)
        self.history.append((int(stamp_ns), self.state, event, new))
        self.state = new
        return True

    @property
    def flying(self) -> bool:
        return self.state in _FLYING


MISSION_STATE_EVENT = "mission_state"


@dataclass(frozen=True)
class MissionTransition:
    """One change of mission state, as ``/mission/state`` carries it (issue 12: typed; on
    the wire an ``Event`` named ``mission_state``, like the operator commands, so recordings
    keep one schema). ``stop_reason`` is set on the way to LANDING / LANDED; ``detail`` holds
    what the transition's cause adds (a yaw deviation, a relocation...)."""

    old: MissionState
    new: MissionState
    event: MissionEvent
    stop_reason: str | None = None
    detail: Mapping[str, object] = field(default_factory=dict)

    def to_event(self, header: Header) -> Event:
        extra = {"stop_reason": self.stop_reason} if self.stop_reason is not None else {}
        return Event(header, MISSION_STATE_EVENT, {
            "from": self.old.value, "to": self.new.value, "event": self.event.value,
            **dict(self.detail), **extra})

    @classmethod
    def from_event(cls, e: Event) -> MissionTransition:
        """The transition carried by ``e``; ``MonoexploreError`` naming it if malformed."""
        d = dict(e.detail)
        try:
            old, new = MissionState(d.pop("from")), MissionState(d.pop("to"))
            ev = MissionEvent(d.pop("event"))
        except (KeyError, ValueError) as exc:
            raise MonoexploreError(f"/mission/state: malformed transition {e.detail!r} "
                                   f"({exc})") from None
        reason = d.pop("stop_reason", None)
        return cls(old, new, ev, None if reason is None else str(reason), d)
