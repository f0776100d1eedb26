"""What every emulator shares: faults on the datagrams it sends, and a low-latency H.264
encoder (libx264 through PyAV)."""

from __future__ import annotations

import heapq
import json
import logging
import math
import random
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from monoexplore.backends.h264 import capture_stamp_sei, with_nal_before_first_slice
from monoexplore.errors import ConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class LinkFaults:
    """Faults on every datagram the emulator sends: ``loss`` (probability), ``delay_ms`` plus
    uniform ``jitter_ms``, ``reorder`` (probability that a datagram is held back behind the
    next one)."""

    loss: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "reorder"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v < 1.0):
                raise ConfigError(f"--{name} must be a probability in [0, 1), got {v}")
        for name in ("delay_ms", "jitter_ms"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 10_000.0):
                raise ConfigError(f"--{name.replace('_', '-')} must be in [0, 10000], got {v}")


class Outbox:
    """Datagrams due at a time (faults applied), sent by :meth:`flush`."""

    def __init__(self, sock: socket.socket, faults: LinkFaults) -> None:
        self.sock, self.faults = sock, faults
        self.rng = random.Random(faults.seed)
        self._heap: list[tuple[int, int, bytes, tuple[str, int]]] = []
        self._n = 0
        self.sent = self.lost = 0

    def put(self, data: bytes, addr: tuple[str, int], now_ns: int) -> None:
        f = self.faults
        if f.loss and self.rng.random() < f.loss:
            self.lost += 1
            return
        due = now_ns + int((f.delay_ms + f.jitter_ms * self.rng.random()) * 1e6)
        if f.reorder and self.rng.random() < f.reorder:
            due += 2_000_000  # behind what follows within 2 ms
        self._n += 1
        heapq.heappush(self._heap, (due, self._n, data, addr))

    def flush(self, now_ns: int) -> None:
        while self._heap and self._heap[0][0] <= now_ns:
            _, _, data, addr = heapq.heappop(self._heap)
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError as exc:  # the client went away: a drone keeps sending
                log.debug("tello emulator: send to %s failed: %s", addr, exc)


class H264Encoder:
    """libx264 through PyAV, tuned for latency: ultrafast, zerolatency, no B-frames, one slice,
    a GOP of ``gop`` frames and SPS/PPS repeated before every IDR."""

    def __init__(self, width: int, height: int, fps: float, gop: int = 15) -> None:
        import av

        cc = av.CodecContext.create("libx264", "w")
        cc.width, cc.height, cc.pix_fmt = width, height, "yuv420p"
        cc.time_base = Fraction(1, max(1, round(fps)))
        cc.framerate = Fraction(max(1, round(fps)), 1)
        cc.thread_count = 1
        cc.options = {"preset": "ultrafast", "tune": "zerolatency", "bf": "0", "g": str(gop),
                      "x264-params": "repeat-headers=1:sliced-threads=0"}
        self._av, self._cc, self._pts = av, cc, 0

    def encode(self, image: np.ndarray) -> list[bytes]:
        av = self._av
        fmt = "gray" if image.ndim == 2 else "rgb24"
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format=fmt)
        frame = frame.reformat(format="yuv420p")
        frame.pts = self._pts
        self._pts += 1
        return [bytes(p) for p in self._cc.encode(frame)]


class TruthLog:
    """An emulator's own ground truth, for scoring a run flown through the wire: the true
    body pose every ``period_s`` as a TUM trajectory (unix time, room frame; a yaw-only
    quaternion: a 2-D score needs no more), and at :meth:`close` ``PATH.json`` with
    ``summary()`` (collisions, clearance, counters). ``path`` None: nothing is written."""

    def __init__(self, path: Path | None, truth: Any, summary: Callable[[], dict],
                 period_s: float = 0.05) -> None:
        self.path, self.truth, self.summary, self.period_s = path, truth, summary, period_s
        self._file = None
        self._next_s = 0.0
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = path.open("w", encoding="utf-8")
            self._file.write("# timestamp tx ty tz qx qy qz qw  (TUM; unix time, the emulated "
                             "drone's body in the room frame)\n")

    def sample(self, now_s: float) -> None:
        if self._file is None or now_s < self._next_s:
            return
        self._next_s = now_s + self.period_s
        p, yaw = self.truth.position, self.truth.yaw
        self._file.write(f"{time.time():.4f} {p[0]:.4f} {p[1]:.4f} {p[2]:.4f} 0 0 "
                         f"{math.sin(yaw / 2):.6f} {math.cos(yaw / 2):.6f}\n")

    def close(self) -> None:
        """Idempotent: the trajectory closed, the summary written once."""
        if self._file is None:
            return
        self._file.close()
        self._file = None
        assert self.path is not None
        self.path.with_suffix(".json").write_text(json.dumps(self.summary(), indent=2) + "\n",
                                                  encoding="utf-8")


def truth_summary(truth: Any) -> dict[str, object]:
    """The emulated flight's safety figures, from the simulator's truth."""
    return {"collisions": truth.collisions, "min_clearance_m": truth.min_clearance_m,
            "flight_time_s": round(truth.flight_time_s, 2),
            "path_length_m": round(truth.path_length_m, 2)}


class WallClockLoop:
    """The emulators' loop: read the link, advance the simulator by the wall time elapsed (in
    steps of at most 20 ms, so that the link is read between them; a slow frame is caught
    up over several steps), then the subclass's outputs. Subclasses set ``sim`` and define
    ``_receive(now_s)``, ``_on_sensor(message, now_s)``, ``_after_step(now_s)`` and
    ``_finish()``."""

    sim: Any
    _t0: float = 0.0
    _unix0: float = 0.0

    def stamped(self, access_units: list[bytes], stamp_ns: int) -> list[bytes]:
        """(issue 15) the encoded frame's access units, each with the SEI stamp of its
        capture at simulator time ``stamp_ns`` and of now (sent to the encoder): a client on
        the same clock measures its camera latency."""
        sei = capture_stamp_sei(self._unix0 + stamp_ns * 1e-9, time.time())
        return [with_nal_before_first_slice(au, sei) for au in access_units]

    def run(self, seconds: float | None = None, stop: Any = None) -> None:
        """Serve until ``seconds`` of wall time have passed, or ``stop`` (an Event) is set,
        or Ctrl-C; ``_finish`` runs in every case."""
        self._t0 = time.monotonic()
        self._unix0 = time.time()  # the simulator's t = 0 on the unix clock (frame stamps)
        sim_ns = 0
        try:
            while True:
                now = time.monotonic() - self._t0
                if (seconds is not None and now >= seconds) or (
                        stop is not None and stop.is_set()):
                    break
                self._receive(now)
                step = min(int(now * 1e9) - sim_ns, 20_000_000)
                if step > 0:
                    for m in self.sim.spin(step):
                        self._on_sensor(m, now)
                    sim_ns += step
                self._after_step(now)
                time.sleep(0.002)
        finally:
            self._finish()

    def _receive(self, now_s: float) -> None:
        raise NotImplementedError

    def _on_sensor(self, m: object, now_s: float) -> None:
        raise NotImplementedError

    def _after_step(self, now_s: float) -> None:
        raise NotImplementedError

    def _finish(self) -> None:
        raise NotImplementedError
