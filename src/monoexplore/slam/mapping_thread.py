"""The mapping thread: a thin harness around :class:`MappingCore` (ORB-SLAM/pyslam style).

A keyframe queue is the mapper's only input; a keyframe waiting in the queue aborts a running
bundle adjustment; the queue length is the back-pressure the tracker checks before inserting
more keyframes; when idle the mapper runs global adjustment. ``inline=True`` does everything in
the caller's thread, deterministically (tests)."""

from __future__ import annotations

import logging
import queue
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from monoexplore.slam.bundle_adjust import BAResult
from monoexplore.slam.map import KeyFrame
from monoexplore.slam.mapper import MappingCore

log = logging.getLogger("monoexplore.slam")

SWITCH_INTERVAL_S = 0.001


class MappingThread:
    """Thin harness: a keyframe queue in front of :class:`MappingCore` (or inline calls).

    Python threads share one interpreter lock, so the mapper *gives way*: while the tracker
    is inside ``tracking()`` the mapper waits at its next pause point (every bundle-adjustment
    evaluation and between mapping steps) instead of halving the tracker's speed."""

    def __init__(self, core: MappingCore, inline: bool = False,
                 ba_runner: Callable[..., BAResult] | None = None) -> None:
        self.core = core
        self.inline = inline
        self._queue: queue.Queue[KeyFrame] = queue.Queue()
        self._stop = threading.Event()
        self._busy = threading.Event()
        self._tracker_idle = threading.Event()
        self._tracker_idle.set()
        if not inline:
            core.pause = self._pause
        if ba_runner is not None:
            core.ba_runner = ba_runner
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        if not inline:
            # a thread wanting the lock waits up to this interval: 5 ms by default, paid each
            # time the tracker gets it back from the mapper (process-wide; documented)
            if sys.getswitchinterval() > SWITCH_INTERVAL_S:
                sys.setswitchinterval(SWITCH_INTERVAL_S)
            self._thread = threading.Thread(target=self._run, name="slam-mapper", daemon=True)
            self._thread.start()

    def submit(self, kf: KeyFrame) -> None:
        if self.inline:
            self.core.add_keyframe(kf)
            if self.core.kf_since_global >= self.core.cfg.inline_global_ba_every_kf:
                self.core.global_ba()
        else:
            self._queue.put(kf)

    @contextmanager
    def tracking(self) -> Iterator[None]:
        """Mark a tracking step: the mapper pauses at its next pause point until it ends."""
        self._tracker_idle.clear()
        try:
            yield
        finally:
            self._tracker_idle.set()

    def _pause(self) -> None:
        self._tracker_idle.wait(timeout=0.2)

    @property
    def queue_size(self) -> int:
        return self._queue.qsize() + int(self._busy.is_set())

    def _abort(self) -> bool:
        return self._stop.is_set() or not self._queue.empty()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                kf = self._queue.get(timeout=0.02)
            except queue.Empty:
                if self.core.global_ba_pending:
                    self._guarded(lambda: self.core.global_ba(self._abort))
                continue
            self._busy.set()
            self._guarded(lambda kf=kf: self.core.add_keyframe(kf, self._abort))
            self._busy.clear()

    def _guarded(self, fn) -> None:
        try:
            fn()
        except Exception as exc:  # keep the tracker alive; the facade reports it
            log.exception("mapper failed")
            self.error = exc
            self._stop.set()

    def wait_idle(self, timeout_s: float = 30.0) -> None:
        """Block until the queue is drained (tests, benchmarks)."""
        if self.inline:
            return
        waited = 0.0
        while (not self._queue.empty() or self._busy.is_set()) and waited < timeout_s:
            self._stop.wait(0.01)
            waited += 0.01

    def stop(self, wait: bool = True) -> None:
        """Stop the mapper; ``wait`` False (a map dropped by a reset): do not wait for its
        current step -- it aborts at its next check and the thread ends on its own -- so that
        the tracker's thread (on hardware, the control loop) never blocks on it (issue 15: a
        reset waited 2.6 s and the mission landed on stale navdata)."""
        self._stop.set()
        if wait:
            self.join()

    @property
    def running(self) -> bool:
        """The thread is still alive (a stopped mapper may be finishing its last step)."""
        return self._thread is not None and self._thread.is_alive()

    def join(self, timeout_s: float = 10.0) -> None:
        """Wait for a stopped mapper's thread to end."""
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None
