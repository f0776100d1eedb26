"""Shared handling of the package's worker processes (bundle adjustment, rendering)."""

from __future__ import annotations

import os
import signal
import subprocess
from dataclasses import dataclass


def stop_worker(proc: subprocess.Popen, timeout_s: float) -> None:
    """End a worker that serves requests on its stdin: close the pipe (its end of input), wait
    up to ``timeout_s``, kill it if it does not exit."""
    try:
        if proc.stdin is not None:
            proc.stdin.close()
        proc.wait(timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired):
        proc.kill()
        proc.wait()


def kill_now(pid: int | None) -> bool:
    """SIGKILL the worker ``pid`` (issue 14 fault injection: a crash, not a request); False
    if there is none."""
    if pid is None:
        return False
    os.kill(pid, signal.SIGKILL)
    return True


@dataclass
class RestartBudget:
    """(issue 14) Deaths and restarts of one kind of worker, at most ``max_restarts``."""

    max_restarts: int
    deaths: int = 0
    restarts: int = 0

    def died(self, proc: subprocess.Popen | None) -> bool:
        """Count a death and reap ``proc``; True if another worker may be started."""
        self.deaths += 1
        if proc is not None:
            stop_worker(proc, 1.0)
        return self.restarts < self.max_restarts

    def status(self, worker: str, **fate: bool) -> dict[str, object]:
        return {"worker": worker, "deaths": self.deaths, "restarts": self.restarts, **fate}
