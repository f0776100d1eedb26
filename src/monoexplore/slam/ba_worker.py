"""Bundle adjustment in a worker process, so the tracker thread keeps the interpreter lock.

SciPy's ``least_squares`` spends much of its time in Python (the LSMR iterations), which in a
thread would take the interpreter lock from the tracker for hundreds of milliseconds at a time.
:class:`ProcessBundleAdjuster` is a drop-in for :func:`bundle_adjust` that pickles the problem
to a fresh interpreter (``python -m monoexplore.slam.ba_server``, so nothing of the caller's
``__main__`` is re-imported) and waits without holding the lock. An abort request (a new
keyframe) reaches the worker as SIGUSR1, checked at every solver iteration. If the worker
cannot be started or dies, the adjustment runs in-process instead.
"""

from __future__ import annotations

import logging
import os
import pickle
import select
import signal
import subprocess
import sys
from collections.abc import Callable

from monoexplore.slam.bundle_adjust import BAProblem, BAResult, bundle_adjust
from monoexplore.worker_process import stop_worker

log = logging.getLogger("monoexplore.slam")

class ProcessBundleAdjuster:
    """Callable like :func:`bundle_adjust`; the work happens in a worker process."""

    def __init__(self) -> None:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1"}  # small matrices: one BLAS thread, no contention
        try:
            self._proc: subprocess.Popen | None = subprocess.Popen(
                [sys.executable, "-m", "monoexplore.slam.ba_server"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        except OSError as exc:
            log.warning("bundle-adjustment worker did not start (%s); adjusting in-process", exc)
            self._proc = None

    def __call__(self, pb: BAProblem, robust_c: float = 4.685, max_nfev: int = 30,
                 should_abort: Callable[[], bool] | None = None,
                 pause: Callable[[], None] | None = None) -> BAResult:
        if self._proc is None or self._proc.poll() is not None:
            return bundle_adjust(pb, robust_c, max_nfev, should_abort, pause=pause)
        try:
            return self._remote(pb, robust_c, max_nfev, should_abort)
        except (OSError, EOFError, pickle.UnpicklingError) as exc:
            log.warning("bundle-adjustment worker failed (%s); adjusting in-process", exc)
            self.close()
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
