"""tum_ardrone's ``autoInit`` as a mission step: take off, hover, climb (about
``init_climb_m``), hover until the SLAM tracks, retry (alternating up/down) on failure; then one
vertical move away and back to settle the metric scale (REFERENCES: "flying 1 m up and down
afterwards gives a good scale estimate").

tum_ardrone asks PTAM for its first keyframe before the climb and its second after it (PTAM's
space bar). Our SLAM's initialiser is automatic (``slam/initializer.py``: two-view geometry
on LK tracks from a reference frame it picks and renews itself), so there is no keyframe to
ask for: the phases keep tum_ardrone's timing -- hover ``first_keyframe_delay_s``, climb,
settle, wait ``second_keyframe_timeout_s`` for tracking -- and the step asks only for what
the caller can do (issue 12: an action that the mission ignored was removed, not faked).

(ours) A retry first turns on the spot by ``retry_turn_rad``: the view that failed is often a
plain wall (issue 11: 0-70 % of a room's walls carry no texture), and trying the same view again
fails the same way. A pure turn never translates the drone. ``airborne=True`` starts the step in
the air (re-initialisation after a lost map): no take-off, no rise, a SLAM reset, then the same
hover-climb-wait sequence.

``update(now_ns, state, slam) -> StepOutput(status, actions)``; the caller executes the actions
(take off, send a command, hold a waypoint with the PID, reset the SLAM).
Phases move only along :data:`TRANSITIONS`; a retry past ``max_attempts`` fails the step.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from monoexplore.control.config import AutoInitConfig
from monoexplore.control.pid import Waypoint, wrap
from monoexplore.fusion.types import FilterState
from monoexplore.messages import CmdVel


class SlamStatus(enum.Enum):
    """What autoInit needs to know from the SLAM (PTAM: INITIALIZING after the first KF)."""

    INITIALISING = "initialising"
    TRACKING = "tracking"  # a map exists and the last frame was tracked well
    LOST = "lost"


class StepStatus(enum.Enum):
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class Takeoff:
    pass


@dataclass(frozen=True)
class SendCommand:
    cmd: CmdVel


@dataclass(frozen=True)
class HoldPosition:
    target: Waypoint


@dataclass(frozen=True)
class ResetSlam:
    pass


Action = Takeoff | SendCommand | HoldPosition | ResetSlam


@dataclass(frozen=True)
class StepOutput:
    status: StepStatus
    actions: tuple[Action, ...]


class Phase(enum.Enum):
    START = "start"
    RISING = "rising"
    TURNING = "turning"  # (ours) before a retry: face another way
    WAIT_FIRST = "wait_first"
    CLIMBING = "climbing"
    SETTLING = "settling"
    WAIT_SECOND = "wait_second"
    SCALE_AWAY = "scale_away"
    SCALE_BACK = "scale_back"
    DONE = "done"
    FAILED = "failed"


class Trigger(enum.Enum):
    BEGIN = "begin"
    TIME_UP = "time_up"
    HEIGHT_REACHED = "height_reached"
    HEADING_REACHED = "heading_reached"
    AIRBORNE = "airborne"
    SLAM_INITIALISING = "slam_initialising"
    SLAM_NOT_INITIALISING = "slam_not_initialising"
    SLAM_TRACKING = "slam_tracking"


_P, _T = Phase, Trigger
_RESET = (ResetSlam(),)
#: (phase, trigger) -> (next phase, one-off actions). A transition to TURNING is a retry.
TRANSITIONS: Mapping[tuple[Phase, Trigger], tuple[Phase, tuple[Action, ...]]] = MappingProxyType({
    (_P.START, _T.BEGIN): (_P.RISING, (Takeoff(), ResetSlam())),
    (_P.START, _T.AIRBORNE): (_P.WAIT_FIRST, _RESET),
    (_P.RISING, _T.TIME_UP): (_P.WAIT_FIRST, ()),
    (_P.TURNING, _T.HEADING_REACHED): (_P.WAIT_FIRST, ()),
    (_P.TURNING, _T.TIME_UP): (_P.WAIT_FIRST, ()),
    (_P.WAIT_FIRST, _T.TIME_UP): (_P.CLIMBING, ()),
    (_P.CLIMBING, _T.HEIGHT_REACHED): (_P.SETTLING, ()),
    (_P.CLIMBING, _T.TIME_UP): (_P.SETTLING, ()),
    (_P.CLIMBING, _T.SLAM_TRACKING): (_P.SCALE_AWAY, ()),  # an automatic initialiser finished
    (_P.SETTLING, _T.SLAM_TRACKING): (_P.SCALE_AWAY, ()),
    (_P.SETTLING, _T.SLAM_INITIALISING): (_P.WAIT_SECOND, ()),
    (_P.SETTLING, _T.SLAM_NOT_INITIALISING): (_P.TURNING, _RESET),
    (_P.WAIT_SECOND, _T.SLAM_TRACKING): (_P.SCALE_AWAY, ()),
    (_P.WAIT_SECOND, _T.TIME_UP): (_P.TURNING, _RESET),
    (_P.SCALE_AWAY, _T.HEIGHT_REACHED): (_P.SCALE_BACK, ()),
    (_P.SCALE_AWAY, _T.TIME_UP): (_P.SCALE_BACK, ()),
    (_P.SCALE_BACK, _T.HEIGHT_REACHED): (_P.DONE, ()),
    (_P.SCALE_BACK, _T.TIME_UP): (_P.DONE, ()),
})


class AutoInit:
    def __init__(self, cfg: AutoInitConfig | None = None, airborne: bool = False) -> None:
        self.cfg = cfg or AutoInitConfig()
        self.airborne = airborne
        self.phase = Phase.START
        self.attempts = 0
        self._turn_goal: Waypoint | None = None
        self.going_up = True
        self._since_ns = 0
        self._z0 = 0.0
        self._home: Waypoint | None = None
        self._away_z = 0.0

    # --- the step -----------------------------------------------------------------------------

    def update(self, now_ns: int, state: FilterState, slam: SlamStatus) -> StepOutput:
        if self.phase is Phase.FAILED:
            return StepOutput(StepStatus.FAILED, (SendCommand(CmdVel()),))
        once: tuple[Action, ...] = ()
        trigger = self._trigger(now_ns, state, slam)
        if trigger is not None and (self.phase, trigger) in TRANSITIONS:
            nxt, once = TRANSITIONS[(self.phase, trigger)]
            self._enter(nxt, now_ns, state)
        status = {Phase.DONE: StepStatus.DONE, Phase.FAILED: StepStatus.FAILED}.get(
            self.phase, StepStatus.RUNNING)
        return StepOutput(status, (*once, self._hold_action(state)))

    def _elapsed(self, now_ns: int) -> float:
        return (now_ns - self._since_ns) * 1e-9

    def _trigger(self, now_ns: int, state: FilterState, slam: SlamStatus) -> Trigger | None:
        c, p, t = self.cfg, self.phase, self._elapsed(now_ns)
        z = float(state.position[2])
        if p is Phase.START:
            return Trigger.AIRBORNE if self.airborne else Trigger.BEGIN
        if p is Phase.TURNING:
            g = self._turn_goal
            if g is None or abs(wrap(state.yaw - g.yaw)) < c.turn_tolerance_rad:
                return Trigger.HEADING_REACHED
            return Trigger.TIME_UP if t >= c.turn_timeout_s else None
        if p is Phase.RISING:
            return Trigger.TIME_UP if t >= c.rise_time_s else None
        if p is Phase.WAIT_FIRST:
            return Trigger.TIME_UP if t >= c.first_keyframe_delay_s else None
        if p in (Phase.CLIMBING, Phase.SETTLING, Phase.WAIT_SECOND) and (
                slam is SlamStatus.TRACKING):
            return Trigger.SLAM_TRACKING
        if p is Phase.CLIMBING:
            if abs(z - self._z0) >= c.init_climb_m:
                return Trigger.HEIGHT_REACHED
            return Trigger.TIME_UP if t >= c.climb_timeout_s else None
        if p is Phase.SETTLING:
            if t < c.wait_time_s:
                return None
            return (Trigger.SLAM_INITIALISING if slam is SlamStatus.INITIALISING
                    else Trigger.SLAM_NOT_INITIALISING)
        if p is Phase.WAIT_SECOND:
            return Trigger.TIME_UP if t >= c.second_keyframe_timeout_s else None
        if p in (Phase.SCALE_AWAY, Phase.SCALE_BACK):
            goal = self._away_z if p is Phase.SCALE_AWAY else self._home.z  # type: ignore[union-attr]
            if abs(z - goal) < c.scale_move_tolerance_m:
                return Trigger.HEIGHT_REACHED
            return Trigger.TIME_UP if t >= c.scale_move_timeout_s else None
        return None

    def _enter(self, phase: Phase, now_ns: int, state: FilterState) -> None:
        c, z = self.cfg, float(state.position[2])
        if phase is Phase.TURNING:  # a retry
            self.attempts += 1
            self.going_up = not self.going_up
            if self.attempts >= c.max_attempts:
                phase = Phase.FAILED
            elif c.retry_turn_rad == 0.0:
                phase = Phase.WAIT_FIRST  # tum_ardrone: try the same view again
            else:
                p = state.position
                self._turn_goal = Waypoint(float(p[0]), float(p[1]), z,
                                           wrap(state.yaw + c.retry_turn_rad))
        if phase is Phase.CLIMBING:
            self._z0 = z
            if z - c.init_climb_m < c.min_height_m:
                self.going_up = True
            elif z + c.init_climb_m > c.max_height_m:
                self.going_up = False
        if phase is Phase.SCALE_AWAY:
            p = state.position
            self._home = Waypoint(float(p[0]), float(p[1]), z, state.yaw)
            up = z + c.scale_move_m <= c.max_height_m
            self._away_z = z + c.scale_move_m if up else max(c.min_height_m, z - c.scale_move_m)
        self.phase, self._since_ns = phase, int(now_ns)

    def _hold_action(self, state: FilterState) -> Action:
        """What to do continuously in the current phase."""
        c = self.cfg
        if self.phase is Phase.TURNING and self._turn_goal is not None:
            return HoldPosition(self._turn_goal)
        if self.phase is Phase.CLIMBING:
            climb = 0.6 * c.speed if self.going_up else -0.3 * c.speed
            return SendCommand(CmdVel(linear_z=climb))
        if self.phase in (Phase.SCALE_AWAY, Phase.SCALE_BACK, Phase.DONE) and self._home:
            h = self._home
            z = self._away_z if self.phase is Phase.SCALE_AWAY else h.z
            return HoldPosition(Waypoint(h.x, h.y, z, h.yaw))
        return SendCommand(CmdVel())  # hover (the AR.Drone holds its position itself)
