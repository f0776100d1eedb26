"""Liveness: is each input a consumer depends on *alive* (something arrived within the topic's
``stale_after_s``) and *on rate* (it arrives at least at ``min_rate_hz``)? Times are receipt
times on the injected clock (integer ns), so simulated and wall time share this code.

A consumer checks before acting and reacts safely when an input is not ``ok``: the controller
hovers when ``/ekf/pose`` is stale (tum_ardrone: "no pose for ~110 ms -> hover"), the planner
does not plan on a stale pose, the drone node hovers when ``/cmd_vel`` stops. An input that never
arrived is not alive.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from monoexplore.bus.bus import Bus, Subscription
from monoexplore.bus.topics import TopicSpec
from monoexplore.clock import NS_PER_S, ns_to_s, s_to_ns
from monoexplore.errors import ConfigError


@dataclass(frozen=True)
class LivenessConfig:
    rate_window_s: float = 1.0  # (ours) the rate is the message count over this trailing window
    min_rate_fraction: float = 0.8  # (ours) used when a topic names no min_rate_hz
    max_rate_fraction: float = 2.0  # (ours) faster than this = a doubled publisher (wiring bug)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_window_s) and self.rate_window_s > 0):
            raise ConfigError(f"liveness.rate_window_s must be > 0, got {self.rate_window_s}")
        if not 0 < self.min_rate_fraction <= 1:
            raise ConfigError(f"liveness.min_rate_fraction must be in (0, 1], got "
                              f"{self.min_rate_fraction}")
        if not self.max_rate_fraction > 1:
            raise ConfigError(f"liveness.max_rate_fraction must be > 1, got "
                              f"{self.max_rate_fraction}")


@dataclass(frozen=True, slots=True)
class InputStatus:
    topic: str
    received: int  # messages seen so far
    age_s: float  # since the last one (inf if none)
    alive: bool
    rate_hz: float | None  # measured over the window; None while the window is not yet full
    on_rate: bool

    @property
    def ok(self) -> bool:
        return self.alive and self.on_rate


def rate_bounds_hz(spec: TopicSpec, cfg: LivenessConfig) -> tuple[float, float] | None:
    """Accepted ``(min, max)`` rate of a topic, ``None`` for an event-driven one."""
    if spec.rate_hz is None:
        return None
    low = spec.min_rate_hz if spec.min_rate_hz is not None else cfg.min_rate_fraction * spec.rate_hz
    return low, cfg.max_rate_fraction * spec.rate_hz


class InputWatch:
    """Liveness of one input. Feed it receipt times with :meth:`observe` (``Liveness`` does this
    from the bus); ask :meth:`status` at the consumer's own time."""

    def __init__(self, spec: TopicSpec, config: LivenessConfig | None = None) -> None:
        self.spec = spec
        self.config = config or LivenessConfig()
        self._bounds = rate_bounds_hz(spec, self.config)
        self._window_ns = s_to_ns(self.config.rate_window_s)
        self._stale_ns = None if spec.stale_after_s is None else s_to_ns(spec.stale_after_s)
        self._times: deque[int] = deque()
        self._first_ns: int | None = None
        self._count = 0
        self._lock = threading.Lock()

    def observe(self, t_ns: int) -> None:
        with self._lock:
            if self._first_ns is None:
                self._first_ns = t_ns
            self._count += 1
            self._times.append(t_ns)
            while self._times and self._times[0] <= t_ns - self._window_ns:
                self._times.popleft()

    def status(self, now_ns: int) -> InputStatus:
        with self._lock:  # the newest receipt time is never dropped from the window deque
            last = self._times[-1] if self._times else None
            in_window = sum(1 for t in self._times if now_ns - self._window_ns < t <= now_ns)
            first, count = self._first_ns, self._count
        age_ns = None if last is None else max(0, now_ns - last)
        alive = age_ns is not None and (self._stale_ns is None or age_ns <= self._stale_ns)
        age_s = math.inf if age_ns is None else ns_to_s(age_ns)
        rate = None
        if first is not None and now_ns - first >= self._window_ns:
            rate = in_window * NS_PER_S / self._window_ns
        return InputStatus(self.spec.name, count, age_s, alive, rate, self._on_rate(rate, alive))

    def _on_rate(self, rate: float | None, alive: bool) -> bool:
        if self._bounds is None:
            return True
        if rate is None:  # first window: judged by staleness alone
            return alive
        return self._bounds[0] <= rate <= self._bounds[1]


@dataclass(frozen=True)
class LivenessReport:
    now_ns: int
    inputs: Mapping[str, InputStatus]

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.inputs.values())

    @property
    def stale(self) -> tuple[str, ...]:
        return tuple(t for t, s in self.inputs.items() if not s.alive)

    @property
    def off_rate(self) -> tuple[str, ...]:
        return tuple(t for t, s in self.inputs.items() if s.alive and not s.on_rate)

    def describe(self) -> str:
        """One line naming every input that is not ok (``"ok"`` if none)."""
        parts = [_describe(s) for s in self.inputs.values() if not s.ok]
        return "; ".join(parts) if parts else "ok"


def _describe(s: InputStatus) -> str:
    if not s.received:
        return f"{s.topic} never received"
    if not s.alive:
        return f"{s.topic} stale for {s.age_s:.3f} s"
    return f"{s.topic} at {s.rate_hz:.1f} Hz (off rate)"


class Liveness:
    """Watches several topics of a bus; :meth:`check` says whether all are alive and on rate."""

    def __init__(self, bus: Bus, topics: Iterable[str], config: LivenessConfig | None = None
                 ) -> None:
        self._clock = bus.clock
        self.watches: dict[str, InputWatch] = {}
        self._subs: list[Subscription] = []
        for topic in topics:
            watch = InputWatch(bus.registry[topic], config)
            self.watches[topic] = watch
            self._subs.append(bus.subscribe(topic, self._observer(watch)))

    def _observer(self, watch: InputWatch) -> Callable[[object], None]:
        clock = self._clock
        return lambda _msg: watch.observe(clock.now_ns())

    def check(self, now_ns: int | None = None) -> LivenessReport:
        now = self._clock.now_ns() if now_ns is None else now_ns
        return LivenessReport(now, {t: w.status(now) for t, w in self.watches.items()})

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
