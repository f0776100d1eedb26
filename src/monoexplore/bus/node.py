"""The thin harness around an algorithm core: :class:`Worker` calls ``handle(msg)`` for every
message of one topic, either *inline* (inside ``publish``: deterministic, for tests and the
simulation loop) or in its own thread fed by a bounded :class:`~monoexplore.bus.bus.Inbox`
(where the thesis has a thread: PTAM's tracker and mapper, the emergency thread). With
``maxlen=1`` a slow consumer always works on the newest message (older ones are dropped and
counted in ``dropped``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from monoexplore.bus.bus import Bus, Inbox, Subscription
from monoexplore.bus.errors import TopicError


class Worker:
    def __init__(self, bus: Bus, topic: str, handle: Callable[[Any], None], *,
                 threaded: bool = False, maxlen: int = 1, name: str | None = None) -> None:
        self.bus, self.topic, self.handle, self.threaded = bus, topic, handle, threaded
        self.maxlen, self.name = maxlen, name or f"worker{topic.replace('/', '-')}"
        self.error: BaseException | None = None
        self._inbox: Inbox[Any] | None = None
        self._sub: Subscription | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    @property
    def dropped(self) -> int:
        return 0 if self._inbox is None else self._inbox.dropped

    def start(self) -> Worker:
        if self._sub is not None or self._inbox is not None:
            raise TopicError(f"{self.name} is already started")
        if not self.threaded:
            self._sub = self.bus.subscribe(self.topic, self.handle)
            return self
        self._inbox = self.bus.subscribe_inbox(self.topic, self.maxlen)
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        assert self._inbox is not None
        while not self._stop.is_set():
            msg = self._inbox.get(timeout_s=0.05)
            if msg is None:
                continue
            try:
                self.handle(msg)
            except BaseException as exc:  # kept for stop(); the thread ends
                self.error = exc
                return

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop delivery; a threaded worker finishes its current message. Re-raises a failure
        of the worker thread."""
        for sub in (self._sub, self._inbox.subscription if self._inbox else None):
            if sub is not None:
                sub.close()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise TopicError(f"{self.name} did not stop within {timeout_s} s")
        if self.error is not None:
            raise self.error

    def __enter__(self) -> Worker:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
