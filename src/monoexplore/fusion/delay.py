"""Delay compensation (tum_ardrone's mechanism): time-stamped queues.

Video arrives ~75 ms after navdata and commands act ~100 ms after they are sent. The estimator
therefore keeps

* a :class:`CommandHistory` -- every command with the time it starts to act (send stamp +
  control delay), so a prediction over any interval uses the command that was acting then;
* a :class:`MeasurementQueue` -- measurements not yet committed, ordered by capture time; the
  committed filter only advances to the :func:`safe_horizon` (no stream can still deliver an
  older packet), so each SLAM pose is fused at its true capture time, in order;
* a :class:`StreamClock` per input stream, which rejects out-of-order packets.

Predicting "now + control delay" is a copy of the committed filter rolled forward through the
queued navdata and then through the commands already sent.
"""

from __future__ import annotations

import bisect
import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class Stream(enum.Enum):
    NAVDATA = "navdata"
    ALTIMETER = "altimeter"
    SLAM = "slam"


_RANK = {Stream.NAVDATA: 0, Stream.ALTIMETER: 1, Stream.SLAM: 2}


@dataclass(order=True, frozen=True)
class Pending:
    """A measurement waiting in the queue, ordered by capture time, then by stream (so equal
    stamps are handled identically however late each packet arrived), then by arrival."""

    t_ns: int
    rank: int
    order: int
    stream: Stream = field(compare=False)
    payload: Any = field(compare=False)


class MeasurementQueue:
    """Measurements ordered by capture time; ``pop_until`` hands them out in that order."""

    def __init__(self) -> None:
        self._items: list[Pending] = []
        self._order = 0

    def push(self, t_ns: int, stream: Stream, payload: Any) -> Pending:
        self._order += 1
        item = Pending(int(t_ns), _RANK[stream], self._order, stream, payload)
        bisect.insort(self._items, item)
        return item

    def pop_until(self, t_ns: int) -> list[Pending]:
        """Remove and return every item with ``t <= t_ns``, oldest first."""
        k = bisect.bisect_right(self._items, t_ns, key=lambda it: it.t_ns)
        out, self._items = self._items[:k], self._items[k:]
        return out

    def __iter__(self):
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    @property
    def latest_ns(self) -> int | None:
        return self._items[-1].t_ns if self._items else None


class CommandHistory:
    """Commands with the time they start acting; zero (hover) before the first one."""

    def __init__(self, control_delay_ns: int) -> None:
        self.delay_ns = int(control_delay_ns)
        self._t: list[int] = []
        self._u: list[np.ndarray] = []
        self._zero = np.zeros(4)

    def add(self, sent_ns: int, u: np.ndarray) -> int:
        """Store a command sent at ``sent_ns``; returns the time it starts acting."""
        t = int(sent_ns) + self.delay_ns
        if self._t and t < self._t[-1]:
            raise ValueError("commands must be added in send order")
        self._t.append(t)
        self._u.append(np.asarray(u, dtype=float))
        return t

    def at(self, t_ns: int) -> np.ndarray:
        """The command acting at ``t_ns``."""
        k = bisect.bisect_right(self._t, t_ns) - 1
        return self._u[k] if k >= 0 else self._zero

    def next_change_after(self, t_ns: int) -> int | None:
        """The first time after ``t_ns`` at which the acting command changes."""
        k = bisect.bisect_right(self._t, t_ns)
        return self._t[k] if k < len(self._t) else None

    def prune_before(self, t_ns: int) -> None:
        """Forget commands superseded before ``t_ns`` (keeps the one acting at ``t_ns``)."""
        k = bisect.bisect_right(self._t, t_ns) - 1
        if k > 0:
            del self._t[:k]
            del self._u[:k]

    @property
    def last_sent_ns(self) -> int | None:
        return self._t[-1] - self.delay_ns if self._t else None

    def __len__(self) -> int:
        return len(self._t)


class StreamClock:
    """Last accepted capture time per stream."""

    def __init__(self) -> None:
        self.last_ns: dict[Stream, int] = {}

    def in_order(self, stream: Stream, t_ns: int) -> bool:
        last = self.last_ns.get(stream)
        return last is None or t_ns > last

    def mark(self, stream: Stream, t_ns: int) -> None:
        self.last_ns[stream] = int(t_ns)

    @property
    def newest_ns(self) -> int | None:
        return max(self.last_ns.values()) if self.last_ns else None

    def live(self, timeout_ns: int) -> set[Stream]:
        """Streams heard from within ``timeout_ns`` of the newest packet of any stream."""
        newest = self.newest_ns
        if newest is None:
            return set()
        return {s for s, t in self.last_ns.items() if newest - t <= timeout_ns}


def safe_horizon(clock: StreamClock, timeout_ns: int, max_lag_ns: int) -> int | None:
    """The latest time up to which no live stream can still deliver an older packet.

    That is the oldest "last stamp" among the live streams, but never more than ``max_lag_ns``
    behind the newest packet (a stalled stream cannot hold the filter back forever).
    """
    newest = clock.newest_ns
    if newest is None:
        return None
    live = clock.live(timeout_ns)
    horizon = min(clock.last_ns[s] for s in live)
    return max(horizon, newest - max_lag_ns)
