"""What every emulator shares: faults on the datagrams it sends, and a low-latency H.264
encoder (libx264 through PyAV)."""

from __future__ import annotations

import heapq
import logging
import math
import random
import socket
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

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
