"""Time as integer nanoseconds from an injected clock.

Simulation and wall time share one code path: every component receives a :class:`Clock` and
never calls ``time.time()`` itself.
"""

from __future__ import annotations

import time
from typing import Protocol

NS_PER_S = 1_000_000_000


def s_to_ns(seconds: float) -> int:
    """Seconds (float) to integer nanoseconds, rounded to the nearest ns."""
    return round(seconds * NS_PER_S)


def ns_to_s(ns: int) -> float:
    """Integer nanoseconds to seconds (float)."""
    return ns / NS_PER_S


class Clock(Protocol):
    def now_ns(self) -> int: ...


class SimClock:
    """A clock that only moves when the simulator advances it (deterministic)."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = int(start_ns)

    def now_ns(self) -> int:
        return self._now_ns

    def advance_ns(self, dt_ns: int) -> int:
        if dt_ns < 0:
            raise ValueError("a clock cannot run backwards")
        self._now_ns += int(dt_ns)
        return self._now_ns

    def set_ns(self, t_ns: int) -> None:
        if t_ns < self._now_ns:
            raise ValueError("a clock cannot run backwards")
        self._now_ns = int(t_ns)


class WallClock:
    """Monotonic wall time, for hardware backends and benchmarks."""

    def __init__(self) -> None:
        self._t0 = time.monotonic_ns()
        #: the unix time of clock zero: a recording's stamps meet a truth log's unix times
        self.unix_at_zero_s = time.time()

    def now_ns(self) -> int:
        return time.monotonic_ns() - self._t0
