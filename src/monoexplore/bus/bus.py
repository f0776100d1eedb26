"""Publish/subscribe on registered topics, behind a :class:`Transport` seam.

:class:`Bus` checks every publication against the :class:`~monoexplore.bus.topics.TopicRegistry`
(unknown topic or wrong message type -> :class:`TopicError`) and hands it to its transport.
:class:`InProcessTransport` delivers synchronously, in global publish order: a message published
from inside a callback is queued and delivered after the current one (FIFO, no recursion), so a
simulation stepped under :class:`~monoexplore.clock.SimClock` is deterministic. Callbacks must be
quick: a threaded node's callback only enqueues (:meth:`Bus.subscribe_inbox`).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Any, Generic, Protocol, TypeVar

from monoexplore.bus.errors import TopicError
from monoexplore.bus.profile import CpuProfile
from monoexplore.bus.topics import TopicRegistry, default_registry
from monoexplore.clock import Clock, ns_to_s

M = TypeVar("M")
Callback = Callable[[Any], None]


class Subscription:
    """Handle returned by ``subscribe``; :meth:`close` stops delivery (idempotent)."""

    __slots__ = ("_close", "topic")

    def __init__(self, topic: str, close: Callable[[], None]) -> None:
        self.topic = topic
        self._close: Callable[[], None] | None = close

    @property
    def active(self) -> bool:
        return self._close is not None

    def close(self) -> None:
        close, self._close = self._close, None
        if close is not None:
            close()


class Transport(Protocol):
    """Moves published messages to subscribers. Another transport (e.g. inter-process) only
    has to implement these three methods."""

    def publish(self, topic: str, msg: object) -> None: ...

    def subscribe(self, topic: str, callback: Callback) -> Subscription: ...

    def close(self) -> None: ...


class InProcessTransport:
    """Synchronous FIFO dispatch in the publishing thread (see module docstring).

    If a callback raises, the message still reaches the other subscribers and the queue is still
    drained; the first exception is then re-raised from the outermost ``publish``. A message
    published by another thread while this one is dispatching is delivered by the dispatching
    thread, in order.
    """

    def __init__(self) -> None:
        self._subs: dict[str, tuple[Callback, ...]] = {}
        self._queue: deque[tuple[str, object]] = deque()
        self._lock = threading.Lock()
        self._dispatching = False
        self.profile: CpuProfile | None = None  # CPU per stage of each callback (issue 13)

    def subscribe(self, topic: str, callback: Callback) -> Subscription:
        with self._lock:  # copy-on-write: dispatch iterates a tuple that never changes
            self._subs[topic] = (*self._subs.get(topic, ()), callback)
        return Subscription(topic, lambda: self._unsubscribe(topic, callback))

    def _unsubscribe(self, topic: str, callback: Callback) -> None:
        with self._lock:
            cbs = list(self._subs.get(topic, ()))
            if callback in cbs:
                cbs.remove(callback)
            self._subs[topic] = tuple(cbs)

    def publish(self, topic: str, msg: object) -> None:
        with self._lock:
            self._queue.append((topic, msg))
            if self._dispatching:
                return
            self._dispatching = True
        self._drain()

    def _drain(self) -> None:
        first: Exception | None = None
        try:
            while True:
                with self._lock:
                    if not self._queue:
                        self._dispatching = False
                        break
                    topic, msg = self._queue.popleft()
                    callbacks = self._subs.get(topic, ())
                prof = self.profile
                for cb in callbacks:
                    try:
                        if prof is None:
                            cb(msg)
                        else:
                            prof.call(cb, msg)
                    except Exception as exc:
                        first = first or exc
        except BaseException:  # KeyboardInterrupt inside a callback: let the next publish drain
            with self._lock:
                self._dispatching = False
            raise
        if first is not None:
            raise first

    def close(self) -> None:
        with self._lock:
            self._subs.clear()
            self._queue.clear()


class Latest(Generic[M]):
    """The most recent message on a topic and when it arrived (bus clock), one snapshot tuple
    so that a reader in another thread never sees a torn update."""

    __slots__ = ("_clock", "_state", "_taken", "subscription", "topic")

    def __init__(self, topic: str, clock: Clock) -> None:
        self.topic = topic
        self._clock = clock
        self._state: tuple[M | None, int | None, int] = (None, None, 0)
        self._taken = 0
        self.subscription: Subscription | None = None

    def _on_msg(self, msg: M) -> None:
        self._state = (msg, self._clock.now_ns(), self._state[2] + 1)

    @property
    def msg(self) -> M | None:
        return self._state[0]

    @property
    def received_ns(self) -> int | None:
        return self._state[1]

    @property
    def count(self) -> int:
        return self._state[2]

    def age_s(self, now_ns: int | None = None) -> float:
        """Seconds since the last message arrived (``inf`` if none has)."""
        received = self._state[1]
        if received is None:
            return float("inf")
        return ns_to_s((self._clock.now_ns() if now_ns is None else now_ns) - received)

    def take(self) -> M | None:
        """The latest message if it is new since the last ``take``, else ``None``."""
        msg, _, count = self._state
        if count == self._taken:
            return None
        self._taken = count
        return msg


class Inbox(Generic[M]):
    """A bounded FIFO of messages for a consumer in its own thread (or polled inline). When
    full, the oldest message is dropped (and counted): a slow consumer sees the newest data."""

    def __init__(self, topic: str, maxlen: int) -> None:
        if not isinstance(maxlen, int) or maxlen < 1:
            raise TopicError(f"inbox for {topic}: maxlen must be an integer >= 1, got {maxlen!r}")
        self.topic = topic
        self._items: deque[M] = deque()
        self._maxlen = maxlen
        self._cond = threading.Condition()
        self.dropped = 0
        self.subscription: Subscription | None = None

    def _on_msg(self, msg: M) -> None:
        with self._cond:
            if len(self._items) >= self._maxlen:
                self._items.popleft()
                self.dropped += 1
            self._items.append(msg)
            self._cond.notify()

    def __len__(self) -> int:
        return len(self._items)

    def get(self, timeout_s: float | None = None) -> M | None:
        """The oldest queued message; waits up to ``timeout_s`` (0 = poll), ``None`` if empty."""
        with self._cond:
            if not self._items and timeout_s != 0:
                self._cond.wait_for(lambda: bool(self._items), timeout_s)
            return self._items.popleft() if self._items else None

    def drain(self) -> list[M]:
        """Every queued message, oldest first, emptying the inbox."""
        with self._cond:
            out = list(self._items)
            self._items.clear()
            return out


class Bus:
    """Typed publish/subscribe over a registry, a clock and a transport."""

    def __init__(
        self,
        clock: Clock,
        registry: TopicRegistry | None = None,
        transport: Transport | None = None,
    ) -> None:
        self.clock = clock
        self.registry = registry if registry is not None else default_registry()
        self._types = {name: spec.msg_type for name, spec in self.registry.items()}
        self._transport: Transport = transport if transport is not None else InProcessTransport()
        self._counts = dict.fromkeys(self._types, 0)
        self._closed = False

    def use_profile(self, profile: CpuProfile | None) -> bool:
        """Time every callback into ``profile`` (:mod:`monoexplore.bus.profile`); False if the
        transport cannot (the callbacks then run untimed)."""
        if not hasattr(self._transport, "profile"):
            return False
        self._transport.profile = profile  # type: ignore[attr-defined]
        return True

    def publish(self, topic: str, msg: object) -> None:
        """Deliver ``msg`` on ``topic``; the message type must be the registered one."""
        expected = self._types.get(topic)
        if expected is None or self._closed:
            raise TopicError("the bus is closed" if self._closed else self._unknown(topic))
        if type(msg) is not expected and not isinstance(msg, expected):
            raise TopicError(f"topic {topic} carries {expected.__name__}, got "
                             f"{type(msg).__name__}")
        self._counts[topic] += 1
        self._transport.publish(topic, msg)

    def subscribe(self, topic: str, callback: Callback) -> Subscription:
        """Call ``callback(msg)`` for every message on ``topic``, in publish order."""
        if topic not in self._types:
            raise TopicError(self._unknown(topic))
        if not callable(callback):
            raise TopicError(f"subscriber to {topic} must be callable, got {callback!r}")
        return self._transport.subscribe(topic, callback)

    def subscribe_latest(self, topic: str) -> Latest[Any]:
        """A :class:`Latest` holder kept up to date with ``topic``."""
        holder: Latest[Any] = Latest(topic, self.clock)
        holder.subscription = self.subscribe(topic, holder._on_msg)
        return holder

    def subscribe_inbox(self, topic: str, maxlen: int = 1) -> Inbox[Any]:
        """An :class:`Inbox` of at most ``maxlen`` pending messages (oldest dropped)."""
        inbox: Inbox[Any] = Inbox(topic, maxlen)
        inbox.subscription = self.subscribe(topic, inbox._on_msg)
        return inbox

    def counts(self) -> dict[str, int]:
        """How many messages were published on each topic."""
        return dict(self._counts)

    def close(self) -> None:
        self._closed = True
        self._transport.close()

    def _unknown(self, topic: str) -> str:
        return f"unknown topic {topic!r}; registered: {', '.join(sorted(self._types))}"
