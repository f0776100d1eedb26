"""Shared handling of the package's worker processes (bundle adjustment, rendering)."""

from __future__ import annotations

import subprocess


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
