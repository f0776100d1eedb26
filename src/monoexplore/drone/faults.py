"""(issue 14) Fault injection around any ``Drone``: what real flights meet, scheduled by
flight time, on the messages the mission receives and the commands it sends.

:class:`FaultyDrone` wraps a drone (the simulator's, in the backend registry) and is itself a
``Drone``: the mission cannot tell it from a bad day. Each :class:`FaultSpec` names a
:class:`FaultKind`, its start (seconds of flight after the take-off command), its duration and
a strength whose meaning is the kind's (table below); random faults draw from one seeded
generator, so a run is reproducible. ``transitions()`` hands out the start/end of every
fault since the last call, for the drone node to publish as events.

| kind | strength | what the mission sees |
|---|---|---|
| camera_blackout | -- | black frames |
| frame_drop | drop probability (0.1, 0.3) | frames missing |
| frame_jitter | extra latency bound, s | each frame arrives late by U(0, strength) (order kept) |
| video_stall | -- | no frames at all |
| exposure_jump | gain (e.g. 0.4, 1.8) | frames darker/brighter at once |
| lighting_ramp | final gain | gain ramps from 1 over the duration, then stays |
| motion_blur | kernel length, px | frames blurred along the image rows |
| garbage_frame | 0 black, 1 noise, 2 wrong size | one frame of garbage at the start |
| navdata_nan | probability per packet | velocities and angles NaN |
| navdata_spike | velocity spike, m/s | 5 % of packets carry a spike on vx |
| navdata_dropout | -- | no navdata packets |
| altimeter_dropout | -- | range NaN (no echo) |
| altimeter_spike | spike, m | 5 % of readings off by +strength |
| altimeter_offset | surface height, m | range shorter by strength (a desk top) |
| battery_sag | reported percentage | battery reads at most strength |
| command_loss | -- | commands not delivered (the drone keeps the last one) |
| wind_gust | force per unit mass, m/s^2 (N/kg) | the hull pushed sideways (seeded direction) |
| wind_drift | force per unit mass, m/s^2 | the same, meant long and weak (a draught) |
| kill_render_worker | -- | the simulator's render worker SIGKILLed at the start |
| kill_ba_worker | -- | the SLAM's bundle-adjustment worker SIGKILLed at the start |

The two wind kinds and the render-worker kill act on the vehicle itself, through the
``hooks`` given beside the drone (the simulator's ``SimFaultHooks``: ``set_wind(ax, ay)``,
``kill_render_worker()``); a real drone has none, so they are refused there. The mission
sees a wind only as a real drone's would: the navdata's velocities and the camera's motion.
The kills end a worker process with SIGKILL (a crash, not a request): the render worker's
frames stop until the simulator has started another (the camera drops them), the bundle
adjuster falls back in-process until its worker is back. The bundle-adjustment worker is
the mission's own: this wrapper only announces that fault, and ``Mission`` kills the worker
on its start event.
"""

from __future__ import annotations

import dataclasses
import enum
import heapq
import math
import random
from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.clock import Clock
from monoexplore.drone.interface import Drone, SensorMessage
from monoexplore.errors import ConfigError
from monoexplore.geometry.camera import CameraModel
from monoexplore.messages import Altimeter, CmdVel, Image, Navdata

_SPIKE_PROB = 0.05


class FaultKind(enum.Enum):
    CAMERA_BLACKOUT = "camera_blackout"
    FRAME_DROP = "frame_drop"
    FRAME_JITTER = "frame_jitter"
    VIDEO_STALL = "video_stall"
    EXPOSURE_JUMP = "exposure_jump"
    LIGHTING_RAMP = "lighting_ramp"
    MOTION_BLUR = "motion_blur"
    GARBAGE_FRAME = "garbage_frame"
    NAVDATA_NAN = "navdata_nan"
    NAVDATA_SPIKE = "navdata_spike"
    NAVDATA_DROPOUT = "navdata_dropout"
    ALTIMETER_DROPOUT = "altimeter_dropout"
    ALTIMETER_SPIKE = "altimeter_spike"
    ALTIMETER_OFFSET = "altimeter_offset"
    BATTERY_SAG = "battery_sag"
    COMMAND_LOSS = "command_loss"
    WIND_GUST = "wind_gust"
    WIND_DRIFT = "wind_drift"
    KILL_RENDER_WORKER = "kill_render_worker"
    KILL_BA_WORKER = "kill_ba_worker"


#: kinds that act on the vehicle, not on its messages: the hooks must have
#: ``set_wind(ax, ay)`` (the simulator's ``SimFaultHooks``)
PHYSICAL = frozenset({FaultKind.WIND_GUST, FaultKind.WIND_DRIFT})


_K = FaultKind
#: the strength a kind needs, if any: (lowest, highest) allowed
_STRENGTH: dict[FaultKind, tuple[float, float]] = {
    _K.FRAME_DROP: (0.0, 1.0), _K.FRAME_JITTER: (0.0, 2.0), _K.EXPOSURE_JUMP: (0.0, 10.0),
    _K.LIGHTING_RAMP: (0.0, 10.0), _K.MOTION_BLUR: (1.0, 101.0), _K.GARBAGE_FRAME: (0.0, 2.0),
    _K.NAVDATA_NAN: (0.0, 1.0), _K.NAVDATA_SPIKE: (0.0, 20.0), _K.ALTIMETER_SPIKE: (0.0, 6.0),
    _K.ALTIMETER_OFFSET: (0.0, 6.0), _K.BATTERY_SAG: (0.0, 100.0),
    _K.WIND_GUST: (0.0, 10.0), _K.WIND_DRIFT: (0.0, 10.0),
}


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``kind`` from ``at_s`` seconds of flight for ``duration_s``."""

    kind: FaultKind
    at_s: float
    duration_s: float = 1.0
    strength: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.kind, FaultKind):
            raise ConfigError(f"faults: kind must be a FaultKind, got {self.kind!r}")
        name = self.kind.value
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise ConfigError(f"faults.{name}.at_s must be >= 0, got {self.at_s}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"faults.{name}.duration_s must be > 0, got {self.duration_s}")
        lo_hi = _STRENGTH.get(self.kind)
        if lo_hi is not None and not (math.isfinite(self.strength)
                                      and lo_hi[0] <= self.strength <= lo_hi[1]):
            raise ConfigError(f"faults.{name}.strength must be in [{lo_hi[0]}, {lo_hi[1]}], "
                              f"got {self.strength}")

    def active(self, flight_s: float) -> bool:
        return self.at_s <= flight_s < self.at_s + self.duration_s

    def describe(self) -> dict[str, object]:
        return {"fault": self.kind.value, "at_s": self.at_s, "duration_s": self.duration_s,
                "strength": self.strength}


@dataclass(frozen=True)
class FaultTransition:
    stamp_ns: int
    spec: FaultSpec
    started: bool  # False: ended


class FaultyDrone:
    """A ``Drone`` that injects ``faults`` into ``target``'s messages and commands."""

    def __init__(self, target: Drone, faults: tuple[FaultSpec, ...], seed: int = 0,
                 hooks: object | None = None) -> None:
        """``hooks``: what acts on the vehicle itself (``set_wind``, ``kill_render_worker``:
        the simulator's ``SimFaultHooks``); default: ``target``, if it has them."""
        self._t = target
        self._hooks = target if hooks is None else hooks
        self.faults = tuple(faults)
        self._rng = random.Random(seed)
        self._np_rng = np.random.default_rng(seed)
        self._takeoff_ns: int | None = None
        self._started: set[int] = set()
        self._active: set[int] = set()
        self._garbage_done: set[int] = set()
        self._pending: list[tuple[int, int, SensorMessage]] = []  # (release, order, message)
        self._order = 0
        self._last_release = 0
        self._transitions: list[FaultTransition] = []
        self.dropped_commands = 0
        winds = [f for f in self.faults if f.kind in PHYSICAL]
        if winds and not callable(getattr(self._hooks, "set_wind", None)):
            raise ConfigError(f"faults.{winds[0].kind.value} acts on the vehicle: it needs the "
                              "simulator (this drone has no set_wind)")
        if any(f.kind is _K.KILL_RENDER_WORKER for f in self.faults) and not callable(
                getattr(self._hooks, "kill_render_worker", None)):
            raise ConfigError("faults.kill_render_worker needs the simulator's render worker "
                              "(this drone has no kill_render_worker)")
        # a direction per wind fault, drawn once (seeded): map frame, radians
        wind_rng = random.Random(seed + 7919)
        self._wind_dir = {i: wind_rng.uniform(-math.pi, math.pi)
                          for i, f in enumerate(self.faults) if f.kind in PHYSICAL}
        self._wind = (0.0, 0.0)

    # --- the Drone protocol -------------------------------------------------------------------
    @property
    def clock(self) -> Clock:
        return self._t.clock

    @property
    def camera(self) -> CameraModel:
        return self._t.camera

    def takeoff(self) -> None:
        if self._takeoff_ns is None:
            self._takeoff_ns = self._t.clock.now_ns()
        self._t.takeoff()

    def land(self) -> None:
        self._t.land()

    def emergency(self) -> None:
        self._t.emergency()

    def send(self, cmd: CmdVel) -> None:
        if self._on(_K.COMMAND_LOSS, self._t.clock.now_ns()):
            self.dropped_commands += 1
            return
        self._t.send(cmd)

    def spin(self, duration_ns: int) -> list[SensorMessage]:
        self._blow(self._t.clock.now_ns())
        out: list[SensorMessage] = []
        for m in self._t.spin(duration_ns):
            m2 = self._apply(m)
            if m2 is not None:
                out.append(m2)
        now = self._t.clock.now_ns()
        self._update_transitions(now)
        return self._release(out, now)

    def close(self) -> None:
        close = getattr(self._t, "close", None)
        if close is not None:
            close()

    # --- faults -------------------------------------------------------------------------------
    def _blow(self, now_ns: int) -> None:
        """Set the vehicle's wind for the next spin: the sum of the active wind faults."""
        if not self._wind_dir:
            return
        t = self._flight_s(now_ns)
        ax = ay = 0.0
        if t is not None:
            for i, a in self._wind_dir.items():
                f = self.faults[i]
                if f.active(t):
                    ax += f.strength * math.cos(a)
                    ay += f.strength * math.sin(a)
        if (ax, ay) != self._wind:
            self._wind = (ax, ay)
            self._hooks.set_wind(ax, ay)  # type: ignore[attr-defined]

    def transitions(self) -> list[FaultTransition]:
        """Starts and ends since the last call (in time order)."""
        out, self._transitions = self._transitions, []
        return out

    def _flight_s(self, stamp_ns: int) -> float | None:
        if self._takeoff_ns is None:
            return None
        return (stamp_ns - self._takeoff_ns) * 1e-9

    def _specs(self, kind: FaultKind, stamp_ns: int) -> list[tuple[int, FaultSpec]]:
        t = self._flight_s(stamp_ns)
        if t is None:
            return []
        return [(i, f) for i, f in enumerate(self.faults) if f.kind is kind and f.active(t)]

    def _on(self, kind: FaultKind, stamp_ns: int) -> bool:
        return bool(self._specs(kind, stamp_ns))

    def _update_transitions(self, now_ns: int) -> None:
        """A start when flight time passes ``at_s``, an end when it passes the end (both in
        one call for a fault shorter than a spin)."""
        t = self._flight_s(now_ns)
        if t is None:
            return
        for i, f in enumerate(self.faults):
            if i not in self._started and t >= f.at_s:
                self._started.add(i)
                self._active.add(i)
                self._transitions.append(FaultTransition(now_ns, f, True))
                if f.kind is _K.KILL_RENDER_WORKER:
                    self._hooks.kill_render_worker()  # type: ignore[attr-defined]
            if i in self._active and t >= f.at_s + f.duration_s:
                self._active.discard(i)
                self._transitions.append(FaultTransition(now_ns, f, False))

    def _apply(self, m: SensorMessage) -> SensorMessage | None:
        if isinstance(m, Image):
            return self._image(m)
        if isinstance(m, Navdata):
            return self._navdata(m)
        if isinstance(m, Altimeter):
            return self._altimeter(m)
        return m

    def _image(self, m: Image) -> Image | None:
        t = m.header.stamp_ns
        if self._on(_K.VIDEO_STALL, t):
            return None
        for _, f in self._specs(_K.FRAME_DROP, t):
            if self._rng.random() < f.strength:
                return None
        data = m.data
        for i, f in self._specs(_K.GARBAGE_FRAME, t):
            if i in self._garbage_done:
                continue
            self._garbage_done.add(i)
            kind = round(f.strength)
            if kind == 0:
                data = np.zeros_like(data)
            elif kind == 1:
                data = self._np_rng.integers(0, 256, size=data.shape, dtype=np.uint8)
            else:  # the wrong size: half the rows and columns
                data = np.ascontiguousarray(data[::2, ::2])
            return Image(m.header, data)
        if self._on(_K.CAMERA_BLACKOUT, t):
            return Image(m.header, np.zeros_like(data))
        gain = 1.0
        for _, f in self._specs(_K.EXPOSURE_JUMP, t):
            gain *= f.strength
        for f in self.faults:  # a ramp holds its final gain once it is over
            if f.kind is _K.LIGHTING_RAMP:
                ft = self._flight_s(t)
                if ft is not None and ft >= f.at_s:
                    a = min((ft - f.at_s) / f.duration_s, 1.0)
                    gain *= 1.0 + a * (f.strength - 1.0)
        if gain != 1.0:
            data = np.clip(data.astype(np.float32) * gain, 0, 255).astype(np.uint8)
        for _, f in self._specs(_K.MOTION_BLUR, t):
            k = max(1, round(f.strength))
            data = cv2.blur(data, (k, 1))
        return m if data is m.data else Image(m.header, data)

    def _navdata(self, m: Navdata) -> Navdata | None:
        t = m.header.stamp_ns
        if self._on(_K.NAVDATA_DROPOUT, t):
            return None
        for _, f in self._specs(_K.NAVDATA_NAN, t):
            if self._rng.random() < f.strength:
                nan = float("nan")
                m = dataclasses.replace(m, roll_rad=nan, pitch_rad=nan, yaw_rad=nan,
                                        vx_mps=nan, vy_mps=nan)
        for _, f in self._specs(_K.NAVDATA_SPIKE, t):
            if self._rng.random() < _SPIKE_PROB:
                m = dataclasses.replace(m, vx_mps=m.vx_mps + f.strength)
        for _, f in self._specs(_K.BATTERY_SAG, t):
            m = dataclasses.replace(m, battery_pct=min(m.battery_pct, f.strength))
        for _, f in self._specs(_K.ALTIMETER_OFFSET, t):
            m = dataclasses.replace(m, altitude_m=max(m.altitude_m - f.strength, 0.0))
        return m

    def _altimeter(self, m: Altimeter) -> Altimeter | None:
        t = m.header.stamp_ns
        if self._on(_K.ALTIMETER_DROPOUT, t):
            return dataclasses.replace(m, range_m=float("nan"))
        for _, f in self._specs(_K.ALTIMETER_OFFSET, t):
            m = dataclasses.replace(m, range_m=max(m.range_m - f.strength, 0.0))
        for _, f in self._specs(_K.ALTIMETER_SPIKE, t):
            if self._rng.random() < _SPIKE_PROB:
                m = dataclasses.replace(m, range_m=m.range_m + f.strength)
        return m

    def _release(self, out: list[SensorMessage], now_ns: int) -> list[SensorMessage]:
        """Frames under jitter wait in a queue until their (later) arrival; everything else
        passes, after any frames due before it (arrival order kept)."""
        ready: list[SensorMessage] = []
        for m in out:
            jit = self._specs(_K.FRAME_JITTER, m.header.stamp_ns) if isinstance(m, Image) else []
            if jit or (isinstance(m, Image) and self._pending):  # behind late frames: wait
                bound = max((f.strength for _, f in jit), default=0.0)
                delay = int(self._rng.uniform(0.0, bound) * 1e9)
                self._last_release = max(now_ns + delay, self._last_release)  # order kept
                heapq.heappush(self._pending, (self._last_release, self._order, m))
                self._order += 1
            else:
                ready.append(m)
        while self._pending and self._pending[0][0] <= now_ns:
            ready.append(heapq.heappop(self._pending)[2])
        return ready
