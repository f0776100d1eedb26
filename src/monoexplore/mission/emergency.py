"""The emergency behaviour of thesis §5.3.1 ("Emergency thread"): when PTAM loses tracking,
hover at once, forget the task, fly on the EKF alone back to the nearest visited position where
features were seen (with the heading it had there), and wait for the SLAM to relocalise; try the
next-nearest such position if it does not; give up after a timeout (the caller then lands:
never wander blind).

A plain object stepped at the control rate (``step``), so it runs inline and deterministically;
it pre-empts every exploration command while it runs, which is what the thesis's thread does.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from monoexplore.control import Waypoint
from monoexplore.control.pid import wrap


@dataclass(frozen=True)
class RecoveryConfig:
    hover_s: float = 1.0
    wait_s: float = 3.0
    timeout_s: float = 25.0
    spacing_m: float = 0.3
    reach_m: float = 0.2
    reach_yaw_rad: float = 0.15
    max_points: int = 400


class RecoveryPhase(enum.Enum):
    IDLE = "idle"
    HOVER = "hover"  # sudden hover, task cancelled
    FLY = "fly"  # EKF only, to the next candidate
    WAIT = "wait"  # at the candidate, waiting for relocalisation
    DONE = "done"
    FAILED = "failed"


class RecoveryInput(enum.Enum):
    START = "start"
    HOVERED = "hovered"
    ARRIVED = "arrived"
    WAITED = "waited"  # waited long enough here: next candidate
    REGAINED = "regained"
    TIMEOUT = "timeout"
    NO_CANDIDATE = "no_candidate"


_P, _I = RecoveryPhase, RecoveryInput
TRANSITIONS: Mapping[tuple[RecoveryPhase, RecoveryInput], RecoveryPhase] = MappingProxyType({
    (_P.IDLE, _I.START): _P.HOVER, (_P.DONE, _I.START): _P.HOVER,
    (_P.FAILED, _I.START): _P.HOVER,
    (_P.HOVER, _I.HOVERED): _P.FLY,
    (_P.FLY, _I.ARRIVED): _P.WAIT,
    (_P.WAIT, _I.WAITED): _P.FLY,
    (_P.HOVER, _I.REGAINED): _P.DONE, (_P.FLY, _I.REGAINED): _P.DONE,
    (_P.WAIT, _I.REGAINED): _P.DONE,
    (_P.HOVER, _I.TIMEOUT): _P.FAILED, (_P.FLY, _I.TIMEOUT): _P.FAILED,
    (_P.WAIT, _I.TIMEOUT): _P.FAILED,
    (_P.FLY, _I.NO_CANDIDATE): _P.FAILED,
})


def nearest_first(points: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Indices of ``points`` (N, >=2) by horizontal distance to ``position``, nearest first."""
    if len(points) == 0:
        return np.zeros(0, dtype=int)
    d = np.linalg.norm(points[:, :2] - position[:2], axis=1)
    return np.argsort(d, kind="stable")


class Recovery:
    """Remembers good-tracking poses; ``start`` on a loss, then ``step`` until DONE/FAILED."""

    def __init__(self, config: RecoveryConfig | None = None) -> None:
        self.config = config or RecoveryConfig()
        self._good: list[tuple[float, float, float, float]] = []  # x, y, z, yaw
        self.phase = RecoveryPhase.IDLE
        self._queue: list[Waypoint] = []
        self.target: Waypoint | None = None
        self._t0 = self._entered = 0

    @property
    def good_positions(self) -> np.ndarray:
        return np.array(self._good).reshape(-1, 4)

    def remember(self, x: float, y: float, z: float, yaw: float) -> None:
        """A pose where SLAM tracked well (features certainly present)."""
        c = self.config
        if self._good:
            last = np.array(self._good[-1][:3])
            if np.linalg.norm(last - (x, y, z)) < c.spacing_m and abs(
                    wrap(self._good[-1][3] - yaw)) < 0.35:
                return
        self._good.append((float(x), float(y), float(z), float(yaw)))
        del self._good[:-c.max_points]

    def start(self, now_ns: int, position: np.ndarray, yaw: float | None = None) -> None:
        """Begin a recovery lost at ``position``. (ours) With no good pose remembered yet (lost
        right after autoInit) and ``yaw`` given, the one candidate is where it was lost: hold
        there and wait to relocalise, rather than land at once (gen-6, training)."""
        pts = self.good_positions
        self._queue = [Waypoint(*pts[i]) for i in nearest_first(pts, np.asarray(position))]
        if not self._queue and yaw is not None:
            self._queue = [Waypoint(*np.asarray(position, dtype=float)[:3], float(yaw))]
        self._t0 = now_ns
        self._go(RecoveryInput.START, now_ns)

    def _go(self, inp: RecoveryInput, now_ns: int) -> None:
        new = TRANSITIONS.get((self.phase, inp))
        if new is None:
            return
        self.phase, self._entered = new, now_ns
        if new is RecoveryPhase.FLY:
            self.target = self._queue.pop(0) if self._queue else None
            if self.target is None:  # nowhere known to go: fail now, never wander blind
                self._go(RecoveryInput.NO_CANDIDATE, now_ns)

    def _input(self, now_ns: int, position: np.ndarray, yaw: float, regained: bool
               ) -> RecoveryInput | None:
        c, since = self.config, (now_ns - self._entered) * 1e-9
        if regained:
            return RecoveryInput.REGAINED
        if (now_ns - self._t0) * 1e-9 > c.timeout_s:
            return RecoveryInput.TIMEOUT
        if self.phase is RecoveryPhase.HOVER and since >= c.hover_s:
            return RecoveryInput.HOVERED
        if self.phase is RecoveryPhase.FLY:
            if self.target is None:
                return RecoveryInput.NO_CANDIDATE
            t = self.target
            if (np.linalg.norm(position - t.position) < c.reach_m
                    and abs(wrap(yaw - t.yaw)) < c.reach_yaw_rad):
                return RecoveryInput.ARRIVED
        if self.phase is RecoveryPhase.WAIT and since >= c.wait_s:
            return RecoveryInput.WAITED
        return None

    def step(self, now_ns: int, position: np.ndarray, yaw: float, regained: bool
             ) -> Waypoint | None:
        """Advance; the waypoint to fly to (None = hover in place)."""
        inp = self._input(now_ns, np.asarray(position, dtype=float), yaw, regained)
        if inp is not None:
            self._go(inp, now_ns)
        if self.phase is RecoveryPhase.FLY:
            return self.target
        return None  # HOVER and WAIT: the firmware's own (optical-flow) hover, not the PID

    @property
    def finished(self) -> bool:
        return self.phase in (RecoveryPhase.DONE, RecoveryPhase.FAILED)
