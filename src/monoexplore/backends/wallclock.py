"""What every hardware backend shares: the wall clock, the camera, ``spin`` as "wait, then
take what arrived", the link's event log that the mission publishes, and the read-only
diagnostics that ``drone check`` prints."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from typing import Protocol

from monoexplore.clock import WallClock
from monoexplore.drone.interface import SensorMessage
from monoexplore.errors import ConfigError
from monoexplore.geometry.camera import CameraModel


class WallClockDrone:
    """Base of a hardware ``Drone``: subclasses implement ``poll()`` (the messages that
    arrived since the last call, in arrival order) and append ``(clock ns, name)`` to
    ``events`` from their link threads."""

    def __init__(self, camera: CameraModel) -> None:
        self._clock = WallClock()
        self._camera = camera
        self.events: list[tuple[int, str]] = []  # (clock ns, what): link loss, landings
        self._drained = 0

    @property
    def clock(self) -> WallClock:
        return self._clock

    @property
    def camera(self) -> CameraModel:
        return self._camera

    def spin(self, duration_ns: int) -> list[SensorMessage]:
        if duration_ns < 0:
            raise ConfigError(f"spin() duration must be >= 0 ns, got {duration_ns}")
        time.sleep(duration_ns * 1e-9)
        return self.poll()

    def poll(self) -> list[SensorMessage]:
        raise NotImplementedError

    def link_events(self) -> list[tuple[int, str]]:
        """The link's events since the last call (the mission publishes them on /events)."""
        n = len(self.events)  # appended by the link threads: read up to a fixed end
        out, self._drained = self.events[self._drained:n], n
        return out

    def _event(self, what: str) -> None:
        self.events.append((self._clock.now_ns(), what))


class _LinkStats(Protocol):
    @property
    def counters(self) -> Mapping[str, int]: ...

    @property
    def decode_ms(self) -> Iterable[float]: ...

    @property
    def latency_ms(self) -> Iterable[tuple[float, float]]: ...


class LinkDiagnostics:
    """What ``drone check`` reads from a backend's link, and nothing that flies: the link's
    counters and video decode times (copies), and the command round trip where the drone
    has a query/reply channel (this base has none: an empty list)."""

    __slots__ = ("_stats",)

    def __init__(self, stats: _LinkStats) -> None:
        self._stats = stats

    def round_trip_ms(self, n: int = 5) -> list[float]:
        return []

    def counters(self) -> dict[str, int]:
        return dict(self._stats.counters)

    def decode_ms(self) -> list[float]:
        return list(self._stats.decode_ms)

    def latency_ms(self) -> list[tuple[float, float]]:
        """(issue 15) (capture -> decoded, sent -> decoded) ms of each frame an emulator
        stamped (empty for a real drone: it stamps none)."""
        return list(self._stats.latency_ms)
