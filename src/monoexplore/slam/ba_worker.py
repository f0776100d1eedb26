"""Bundle adjustment in a worker process, so the tracker thread keeps the interpreter lock.

SciPy's ``least_squares`` spends much of its time in Python (the LSMR iterations), which in a
thread would take the interpreter lock from the tracker for hundreds of milliseconds at a time.
:class:`ProcessBundleAdjuster` is a drop-in for :func:`bundle_adjust` that pickles the problem
to a fresh interpreter (``python -m monoexplore.slam.ba_server``, so nothing of the caller's
``__main__`` is re-imported) and waits without holding the lock. An abort request (a new
keyframe) reaches the worker as SIGUSR1, checked at every solver iteration.

A worker that dies (issue 14: killed mid-flight) is restarted, at most ``max_restarts`` times;
the adjustment it was doing runs in-process meanwhile. Past that, or if no worker can be
started, every adjustment runs in-process (slower: the tracker then shares the interpreter
lock with the solver). ``status()`` says which happened, for the run report.
"""

from __future__ import annotations

import logging
import os
import pickle
import select
import signal
import subprocess
import sys
import threading
from collections.abc import Callable

from monoexplore.slam.bundle_adjust import BAProblem, BAResult, bundle_adjust
from monoexplore.worker_process import RestartBudget, stop_worker

log = logging.getLogger("monoexplore.slam")

class ProcessBundleAdjuster:
    """Callable like :func:`bundle_adjust`; the work happens in a worker process."""

    def __init__(self, max_restarts: int = 3) -> None:
        self.budget = RestartBudget(max_restarts)
        self.in_process = False  # True once every adjustment runs here (no worker left)
        self._proc: subprocess.Popen | None = None
        # one adjustment at a time: a mapper stopped without waiting (a map reset) may still
        # be finishing its last, aborted one while the next map's mapper asks for its first
        self._lock = threading.Lock()
        self._start()

    def _start(self) -> bool:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1"}  # small matrices: one BLAS thread, no contention
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "monoexplore.slam.ba_server"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
            return True
        except OSError as exc:
            log.warning("bundle-adjustment worker did not start (%s); adjusting in-process", exc)
            self._proc, self.in_process = None, True
            return False

    @property
    def pid(self) -> int | None:
        """The worker's process id (None: adjusting in-process)."""
        return None if self._proc is None else self._proc.pid

    def status(self) -> dict[str, object]:
        return self.budget.status("bundle_adjustment", in_process=self.in_process)

    def _lost_worker(self, why: object) -> None:
        """The worker is gone: restart it (within ``max_restarts``) or adjust in-process."""
        proc, self._proc = self._proc, None
        b = self.budget
        if b.died(proc) and self._start():
            b.restarts += 1
            log.warning("bundle-adjustment worker died (%s): restarted (%d of %d)", why,
                        b.restarts, b.max_restarts)
        else:
            self.in_process = True
            log.warning("bundle-adjustment worker died (%s): adjusting in-process from now on",
                        why)

    def __call__(self, pb: BAProblem, robust_c: float = 4.685, max_nfev: int = 30,
                 should_abort: Callable[[], bool] | None = None,
                 pause: Callable[[], None] | None = None) -> BAResult:
        with self._lock:
            return self._adjust(pb, robust_c, max_nfev, should_abort, pause)

    def _adjust(self, pb: BAProblem, robust_c: float, max_nfev: int,
                should_abort: Callable[[], bool] | None,
                pause: Callable[[], None] | None) -> BAResult:
        if self._proc is not None and self._proc.poll() is not None:
            self._lost_worker(f"exit code {self._proc.poll()}")
        if self._proc is None:
            return bundle_adjust(pb, robust_c, max_nfev, should_abort, pause=pause)
        try:
            return self._remote(pb, robust_c, max_nfev, should_abort)
        except (OSError, EOFError, pickle.UnpicklingError) as exc:
            self._lost_worker(exc)
            return bundle_adjust(pb, robust_c, max_nfev, should_abort, pause=pause)

    def _remote(self, pb: BAProblem, robust_c: float, max_nfev: int,
                should_abort: Callable[[], bool] | None) -> BAResult:
        proc = self._proc
        assert proc is not None and proc.stdin is not None and proc.stdout is not None
        pickle.dump((pb, robust_c, max_nfev), proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        proc.stdin.flush()
        signalled = False
        while not select.select([proc.stdout], [], [], 0.01)[0]:
            if proc.poll() is not None:
                raise EOFError("worker exited")
            if not signalled and should_abort is not None and should_abort():
                proc.send_signal(signal.SIGUSR1)
                signalled = True
        return pickle.load(proc.stdout)

    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            stop_worker(proc, 5.0)
