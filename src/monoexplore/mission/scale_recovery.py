"""Scale recovery (issue 11; ours, after tum_ardrone's autoInit): a map without a trustworthy
metric scale is never explored. After a SLAM map reset, or when the scale stops converging,
the mission holds its place and excites the scale estimator with the motion autoInit uses --
vertical moves measured by the altimeter -- until the fused scale is trusted, or lands after
a bounded time.

A plain object stepped at the control rate (``step``), like :class:`~.emergency.Recovery`:
inline and deterministic. Phases follow the explicit table :data:`TRANSITIONS`.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from monoexplore.control import Waypoint
from monoexplore.fusion.types import FilterState


@dataclass(frozen=True)
class ScaleRecoveryConfig:
    max_relative_std: float = 0.1  # the scale is trusted at or below this relative 1-sigma
    move_m: float = 0.6  # vertical excitation, autoInit's scale move (up, then back down)
    min_height_m: float = 0.6  # never excite below this (map z, above the take-off floor)
    max_height_m: float = 2.0  # nor above this (autoInit's ceiling guard)
    reach_m: float = 0.12  # a vertical target counts as reached within this
    settle_s: float = 1.0  # hover first: the SLAM tracks the new map before moving
    move_timeout_s: float = 10.0  # a move that does not arrive by then turns back (descents
    # are slow: the AR.Drone's descent rate is limited, tum_ardrone's PID drops at -0.25)
    trusted_hold_s: float = 1.0  # trusted for this long (continuously) = recovered
    climb_gain: float = 1.0  # climb command per metre of altimeter error (height control on
    max_climb: float = 0.5  # the altimeter alone: the filter's vertical velocity may be wrong
    max_descent: float = -0.3  # while the scale is bad, and its D term then stalls the move)
    timeout_s: float = 40.0  # not recovered by then: fail (the mission lands)
    # a new alignment that puts the held drone further than this from where it held (dead
    # reckoning drifts centimetres in these seconds) is implausible: refused, SLAM restarted
    max_alignment_jump_m: float = 1.0


class ScalePhase(enum.Enum):
    IDLE = "idle"
    SETTLE = "settle"  # hover, let the SLAM track the new map
    UP = "up"
    DOWN = "down"
    DONE = "done"
    FAILED = "failed"


class ScaleInput(enum.Enum):
    START = "start"
    SETTLED = "settled"
    ARRIVED = "arrived"  # a vertical move reached its target (or timed out)
    TRUSTED = "trusted"
    TIMEOUT = "timeout"


_P, _I = ScalePhase, ScaleInput
TRANSITIONS: Mapping[tuple[ScalePhase, ScaleInput], ScalePhase] = MappingProxyType({
    **{(p, _I.START): _P.SETTLE for p in (_P.IDLE, _P.DONE, _P.FAILED)},
    (_P.SETTLE, _I.SETTLED): _P.UP,
    (_P.UP, _I.ARRIVED): _P.DOWN,
    (_P.DOWN, _I.ARRIVED): _P.UP,
    **{(p, _I.TRUSTED): _P.DONE for p in (_P.SETTLE, _P.UP, _P.DOWN)},
    **{(p, _I.TIMEOUT): _P.FAILED for p in (_P.SETTLE, _P.UP, _P.DOWN)},
})


def scale_trusted(state: FilterState, max_relative_std: float) -> bool:
    """The map has a metric scale the planner may act on: aligned (a SLAM->map similarity
    exists for the current SLAM map) and the scale's relative 1-sigma within the bound."""
    return (state.scale is not None and state.scale_std is not None
            and np.isfinite(state.scale_std) and state.scale_std <= max_relative_std)


def excitation_heights(base_z: float, cfg: ScaleRecoveryConfig) -> tuple[float, float]:
    """(high, low) heights of the vertical excitation: ``move_m`` apart within the height
    limits, starting from ``base_z`` (up first, unless the ceiling guard leaves no room)."""
    high = min(max(base_z, cfg.min_height_m) + cfg.move_m, cfg.max_height_m)
    low = max(high - cfg.move_m, cfg.min_height_m)
    return high, low


class ScaleRecovery:
    """``start(now, state)`` holds the current position; ``step(now, state, trusted)`` returns
    the waypoint to hold until the phase is DONE or FAILED."""

    def __init__(self, config: ScaleRecoveryConfig | None = None) -> None:
        self.config = config or ScaleRecoveryConfig()
        self.phase = ScalePhase.IDLE
        self.anchor: Waypoint | None = None
        self.high = self.low = 0.0
        self.moves = 0
        self._t0 = self._entered = 0
        self._trusted_since: int | None = None

    def start(self, now_ns: int, state: FilterState, base_z: float | None = None) -> None:
        """Hold here; excite between ``base_z`` (default: the current height; the mission
        passes its cruise height) and ``move_m`` above it."""
        p = state.position
        z = float(p[2]) if base_z is None else float(base_z)
        self.anchor = Waypoint(float(p[0]), float(p[1]), z, state.yaw)
        self.high, self.low = excitation_heights(z, self.config)
        self.moves, self._t0, self._trusted_since = 0, now_ns, None
        self._go(ScaleInput.START, now_ns)

    def _go(self, inp: ScaleInput, now_ns: int) -> bool:
        new = TRANSITIONS.get((self.phase, inp))
        if new is None:
            return False
        self.phase, self._entered = new, now_ns
        self.moves += new in (ScalePhase.UP, ScalePhase.DOWN)
        return True

    def target(self) -> Waypoint | None:
        a = self.anchor
        if a is None or self.phase in (ScalePhase.DONE, ScalePhase.FAILED, ScalePhase.IDLE):
            return None
        z = {ScalePhase.UP: self.high, ScalePhase.DOWN: self.low}.get(self.phase, a.z)
        return Waypoint(a.x, a.y, z, a.yaw)

    def _input(self, now_ns: int, z: float, trusted: bool) -> ScaleInput | None:
        """``z``: the height the moves are judged by (the altimeter's, when there is one)."""
        c, since = self.config, (now_ns - self._entered) * 1e-9
        self._trusted_since = (self._trusted_since or now_ns) if trusted else None
        if trusted and (now_ns - self._trusted_since) * 1e-9 >= c.trusted_hold_s:
            return ScaleInput.TRUSTED
        if (now_ns - self._t0) * 1e-9 > c.timeout_s:
            return ScaleInput.TIMEOUT
        if self.phase is ScalePhase.SETTLE:
            return ScaleInput.SETTLED if since >= c.settle_s else None
        goal = self.high if self.phase is ScalePhase.UP else self.low
        if abs(z - goal) <= c.reach_m or since >= c.move_timeout_s:
            return ScaleInput.ARRIVED
        return None

    def step(self, now_ns: int, state: FilterState, trusted: bool,
             height_m: float | None = None) -> Waypoint | None:
        """Advance one control period; the waypoint to hold (None once DONE / FAILED).
        ``height_m``: the measured height over the floor (default: the filter's z)."""
        if self.phase in (ScalePhase.SETTLE, ScalePhase.UP, ScalePhase.DOWN):
            z = float(state.position[2]) if height_m is None else float(height_m)
            inp = self._input(now_ns, z, trusted)
            if inp is not None:
                self._go(inp, now_ns)
        return self.target()

    def climb(self, height_m: float | None) -> float | None:
        """The climb command towards this phase's height from the measured height over the
        floor (altimeter range + the ground elevation under the drone); None without one."""
        wp = self.target()
        if wp is None or height_m is None or not np.isfinite(height_m):
            return None
        c = self.config
        u = c.climb_gain * (wp.z - height_m)
        return float(min(c.max_climb, max(c.max_descent, u)))

    def implausible(self, state: FilterState) -> float | None:
        """The horizontal jump (m) of the recovered pose from the held anchor if it exceeds
        ``max_alignment_jump_m``, else None."""
        a = self.anchor
        if a is None:
            return None
        jump = float(np.hypot(state.position[0] - a.x, state.position[1] - a.y))
        return jump if jump > self.config.max_alignment_jump_m else None

    def retry(self, now_ns: int) -> None:
        """Start the excitation over on a fresh SLAM map, keeping the anchor and the clock
        (the timeout bounds the whole recovery)."""
        self.phase, self._entered, self._trusted_since = ScalePhase.SETTLE, now_ns, None

    def elapsed_s(self, now_ns: int) -> float:
        return (now_ns - self._t0) * 1e-9
