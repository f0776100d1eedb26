"""A recorded flight served with a time slider: the recording's messages are replayed into a
fresh bus (under a ``SimClock``) that the same :class:`StationTap` watches; seeking backwards
rebuilds the bus from the start. Commands are refused (there is no drone)."""

from __future__ import annotations

import bisect
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from monoexplore.bus import Bus, RecordedMessage, read_recording
from monoexplore.clock import SimClock
from monoexplore.errors import MonoexploreError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.messages import Image
from monoexplore.mission.commands import CommandRequest
from monoexplore.mission.topics import mission_registry
from monoexplore.station import payloads as pl
from monoexplore.station.config import StationConfig
from monoexplore.station.tap import StationTap
from monoexplore.station.topics import PROBE, with_station_topics

_SKIP = {"/cmd_vel"}
_DECIMATE_NS = {"/drone/navdata": 50_000_000, "/drone/altimeter": 100_000_000}


class ReplaySession:
    mode = "replay"

    def __init__(self, recording: str | Path, config: StationConfig | None = None) -> None:
        self.cfg = config or StationConfig()
        self.path = Path(recording)
        if not self.path.is_file():
            raise MonoexploreError(f"--replay: no such recording {self.path}")
        self.camera = ardrone_front_camera()
        self.messages: list[RecordedMessage] = []
        self.frames: list[tuple[int, bytes, int]] = []  # (log time, JPEG, stamp)
        self._load()
        if not self.messages:
            raise MonoexploreError(f"--replay: {self.path} holds no messages")
        self.t0_ns, self.t1_ns = self.messages[0].log_time_ns, self.messages[-1].log_time_ns
        self._times = [m.log_time_ns for m in self.messages]
        self._frame_times = [f[0] for f in self.frames]
        self._lock = threading.Lock()
        self.t_ns, self.playing, self.speed = self.t0_ns, True, 1.0
        self._wall = time.perf_counter()
        self._rebuild()

    def _load(self) -> None:
        last: dict[str, int] = {}
        frame_gap = int(1e9 / self.cfg.camera_hz)
        for rm in read_recording(self.path):
            t, topic = rm.log_time_ns, rm.topic
            if topic in _SKIP:
                continue
            gap = frame_gap if topic == "/drone/image" else _DECIMATE_NS.get(topic, 0)
            if gap and t - last.get(topic, -(10**18)) < gap:
                continue
            last[topic] = t
            if isinstance(rm.msg, Image):  # kept as JPEG bytes: bounded memory
                self.frames.append((t, pl.jpeg_bytes(rm.msg, self.cfg.jpeg_quality),
                                    rm.msg.header.stamp_ns))
                continue
            self.messages.append(rm)

    def _rebuild(self) -> None:
        self.clock = SimClock()
        self.bus = Bus(self.clock, with_station_topics(mission_registry()))
        self.tap = StationTap(self.bus, self.cfg)
        self._next = 0

    def _apply_until(self, t_ns: int) -> None:
        end = bisect.bisect_right(self._times, t_ns)
        for rm in self.messages[self._next:end]:
            self.clock.set_ns(max(self.clock.now_ns(), rm.log_time_ns))
            self.bus.publish(rm.topic, rm.msg)
        self._next = max(self._next, end)
        self.clock.set_ns(max(self.clock.now_ns(), t_ns))

    # --- controls (any thread) ------------------------------------------------------------
    def seek(self, t_s: float) -> None:
        with self._lock:
            t = int(self.t0_ns + float(np.clip(t_s, 0.0, self.duration_s)) * 1e9)
            if t < self.t_ns:
                self._rebuild()
            self.t_ns = t
            self._apply_until(t)

    def set_playing(self, playing: bool, speed: float | None = None) -> None:
        with self._lock:
            self.playing = bool(playing)
            if speed is not None and np.isfinite(speed) and 0 < speed <= 50:
                self.speed = float(speed)

    @property
    def duration_s(self) -> float:
        return (self.t1_ns - self.t0_ns) * 1e-9

    def advance(self) -> None:
        """Move the replay clock by the wall time since the last call (when playing)."""
        now = time.perf_counter()
        dt, self._wall = now - self._wall, now
        with self._lock:
            if self.playing:
                self.t_ns = min(self.t1_ns, self.t_ns + int(dt * self.speed * 1e9))
                if self.t_ns >= self.t1_ns:
                    self.playing = False
            self._apply_until(self.t_ns)

    def submit(self, req: CommandRequest) -> str | None:
        return "replay: there is no drone to command"

    def extras(self) -> dict[str, Any]:
        """The replay clock, and the live session's recorded probe (``/station/probe``)."""
        probe = self.tap.latest[PROBE].msg
        return {"probe": {} if probe is None else dict(probe.detail),
                "replay": {"t_s": round((self.t_ns - self.t0_ns) * 1e-9, 2),
                           "duration_s": round(self.duration_s, 2), "playing": self.playing,
                           "speed": self.speed, "file": self.path.name}}

    def camera_frame(self) -> tuple[bytes, int] | None:
        i = bisect.bisect_right(self._frame_times, self.t_ns) - 1
        return None if i < 0 else (self.frames[i][1], self.frames[i][2])

    def close(self) -> None:
        pass

    def land_and_stop(self, timeout_s: float = 0.0) -> None:
        pass
