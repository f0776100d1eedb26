"""Target reached (thesis §5.1.1, tum_ardrone ``KIFlyTo``): the drone must come within
``reach_dist_m`` of the target (and ``yaw_tolerance_rad`` of its yaw) once, then stay within
``stay_within_m`` for ``stay_time_s``, and SLAM tracking must be GOOD -- only then is the
"target reached" event published. An explicit transition table drives the phases."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from monoexplore.control.config import TargetConfig
from monoexplore.control.pid import Waypoint, wrap
from monoexplore.fusion.types import FilterState
from monoexplore.messages import Event, Header

TARGET_REACHED = "target_reached"


class TargetPhase(enum.Enum):
    APPROACHING = "approaching"
    WITHIN = "within"  # reached once, now has to stay
    REACHED = "reached"


class TargetInput(enum.Enum):
    ENTERED = "entered"  # within reach distance (and yaw), tracking good
    LEFT = "left"  # outside the stay-within distance (or yaw)
    HELD = "held"  # within for the stay time, tracking good
    NOTHING = "nothing"


_P, _N = TargetPhase, TargetInput
TRANSITIONS: Mapping[tuple[TargetPhase, TargetInput], TargetPhase] = MappingProxyType({
    (_P.APPROACHING, _N.ENTERED): _P.WITHIN,
    (_P.WITHIN, _N.LEFT): _P.APPROACHING,
    (_P.WITHIN, _N.HELD): _P.REACHED,
})


class TargetReachedRule:
    """``update(state, now_ns)`` returns the "target reached" event once, else None."""

    def __init__(self, cfg: TargetConfig | None = None) -> None:
        self.cfg = cfg or TargetConfig()
        self.target: Waypoint | None = None
        self.phase = TargetPhase.APPROACHING
        self._within_since_ns = 0
        self._seq = 0

    def reset(self, target: Waypoint) -> None:
        self.target = target
        self.phase = TargetPhase.APPROACHING

    def distances(self, state: FilterState) -> tuple[float, float]:
        """(position distance, absolute yaw error) to the target."""
        assert self.target is not None
        d = float(np.linalg.norm(state.position - self.target.position))
        return d, abs(wrap(state.yaw - self.target.yaw))

    def classify(self, state: FilterState, now_ns: int) -> TargetInput:
        c = self.cfg
        dist, dyaw = self.distances(state)
        good = state.tracking_good or not c.require_tracking
        if self.phase is TargetPhase.APPROACHING:
            ok = dist < c.reach_dist_m and dyaw < c.yaw_tolerance_rad and good
            return TargetInput.ENTERED if ok else TargetInput.NOTHING
        if dist > c.stay_within_m or dyaw > c.yaw_tolerance_rad:
            return TargetInput.LEFT
        held = (now_ns - self._within_since_ns) * 1e-9 >= c.stay_time_s
        return TargetInput.HELD if held and good else TargetInput.NOTHING

    def update(self, state: FilterState, now_ns: int) -> Event | None:
        if self.target is None or self.phase is TargetPhase.REACHED or state.stale:
            return None
        inp = self.classify(state, now_ns)
        new = TRANSITIONS.get((self.phase, inp), self.phase)
        if new is TargetPhase.WITHIN and self.phase is TargetPhase.APPROACHING:
            self._within_since_ns = int(now_ns)
        self.phase = new
        if new is not TargetPhase.REACHED:
            return None
        self._seq += 1
        t = self.target
        return Event(Header(self._seq, int(now_ns), "map"), TARGET_REACHED,
                     {"x": t.x, "y": t.y, "z": t.z, "yaw": t.yaw,
                      "distance_m": self.distances(state)[0]})

    @property
    def reached(self) -> bool:
        return self.phase is TargetPhase.REACHED
