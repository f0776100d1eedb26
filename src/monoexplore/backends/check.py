"""``monoexplore drone check``: connect to a drone, stream for a few seconds without taking
off, measure, disconnect. For a hardware backend (or its emulator) before the first flight."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from monoexplore.backends.registry import open_backend
from monoexplore.errors import ConfigError
from monoexplore.messages import Altimeter, Image, Navdata


def _pct(values: np.ndarray, q: float) -> float | None:
    return None if len(values) == 0 else round(float(np.percentile(values, q)), 2)


def drone_check(spec: str, seconds: float = 5.0, **options: Any) -> dict[str, Any]:
    """Open ``spec``, collect ``seconds`` of sensor messages on the ground, close. Returns
    battery, video fps and decode time, navdata and altimeter rates, the command round trip
    (where the backend has a command channel) and the declared capabilities."""
    if not (math.isfinite(seconds) and 0.5 <= seconds <= 120.0):
        raise ConfigError(f"--seconds must be in [0.5, 120], got {seconds}")
    t_open = time.perf_counter()
    backend = open_backend(spec, options.pop("room", "airlab"), 1, **options)
    connect_s = time.perf_counter() - t_open
    drone = backend.drone
    counts = {"navdata": 0, "altimeter": 0, "camera": 0}
    battery, size = math.nan, None
    clock = drone.clock
    t0 = clock.now_ns()
    try:
        while clock.now_ns() - t0 < int(seconds * 1e9):
            for m in drone.spin(20_000_000):
                if isinstance(m, Navdata):
                    counts["navdata"] += 1
                    battery = m.battery_pct
                elif isinstance(m, Altimeter):
                    counts["altimeter"] += 1
                elif isinstance(m, Image):
                    counts["camera"] += 1
                    size = (m.width, m.height)
        elapsed = (clock.now_ns() - t0) * 1e-9
        diag = backend.diagnostics
        rtt = diag.round_trip_ms(5) if diag is not None else None
        decode = diag.decode_ms() if diag is not None else []
        lat = np.array(diag.latency_ms() if diag is not None else [], dtype=float).reshape(-1, 2)
        counters = diag.counters() if diag is not None else None
    finally:
        backend.close()
    c = backend.capabilities
    return {
        "drone": spec, "backend": c.name, "connect_s": round(connect_s, 3),
        "seconds": round(elapsed, 2), "battery_pct": battery,
        "video_fps": round(counts["camera"] / elapsed, 2), "image_size": size,
        "navdata_hz": round(counts["navdata"] / elapsed, 2),
        "altimeter_hz": round(counts["altimeter"] / elapsed, 2),
        "command_rtt_ms_p50": _pct(np.asarray(rtt or [], dtype=float), 50),
        "decode_ms_p50": _pct(np.asarray(decode, dtype=float), 50),
        "decode_ms_p99": _pct(np.asarray(decode, dtype=float), 99),
        # (issue 15) only against our emulators (they stamp each frame's capture and send
        # times in an SEI); null for a real drone
        "camera_latency_ms_p50": _pct(lat[:, 0], 50), "camera_latency_ms_p95": _pct(lat[:, 0], 95),
        "wire_latency_ms_p50": _pct(lat[:, 1], 50), "wire_latency_ms_p95": _pct(lat[:, 1], 95),
        "latency_frames": len(lat),
        "link_counters": counters,
        "declared": {"camera_rate_hz": c.camera_rate_hz, "navdata_rate_hz": c.navdata_rate_hz,
                     "camera_latency_s": c.camera_latency_s},
    }
