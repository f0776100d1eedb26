"""Helpers for the hardware-backend tests against the emulators (issue 15)."""

from __future__ import annotations

import time


def spin_for(drone, seconds: float, truth=None) -> list:
    """Spin ``seconds`` of wall time, or (``truth``) until the emulated drone's own clock has
    advanced ``seconds`` (a loaded machine runs the emulator slower than the wall)."""
    out: list = []
    t_end = time.monotonic() + (seconds if truth is None else 10 * seconds)
    sim0 = None if truth is None else truth.time_s
    while time.monotonic() < t_end:
        out += drone.spin(50_000_000)
        if truth is not None and truth.time_s - sim0 >= seconds:
            break
    return out
