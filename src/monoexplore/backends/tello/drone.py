"""The Tello behind the ``Drone`` protocol, on the wall clock.

* ``spin(d)`` waits ``d`` and returns what arrived: ``Navdata`` and ``Altimeter`` from each
  state datagram (~10 Hz) and the newest decoded frame (older ones not taken are dropped, as
  a live camera's are); each stamp is the arrival time minus the declared latency.
* ``send(cmd)`` sets the sticks; a sender thread repeats ``rc`` at ``rc_rate_hz`` (which is
  also the keepalive the Tello's 15 s auto-land needs).
* ``takeoff``/``land`` answer at once: the flight state (which a Tello does not report) is
  kept here from the replies, ``TAKING_OFF`` until the ``takeoff`` reply, ``LANDING`` until
  the ``land`` reply.
* Link loss: no state for ``hover_after_s`` -> sticks centred (the Tello hovers); for
  ``land_after_s`` -> ``land`` is sent every second until the link answers or the drone is
  down.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from dataclasses import dataclass, field

from monoexplore.backends.tello.client import TelloClient, TelloLinkError
from monoexplore.backends.tello.protocol import (
    RcScale,
    TelloPorts,
    altimeter_from_state,
    navdata_from_state,
    rc_from_cmd,
)
from monoexplore.backends.wallclock import LinkDiagnostics, WallClockDrone
from monoexplore.drone.interface import SensorMessage
from monoexplore.errors import ConfigError
from monoexplore.geometry.camera import CameraModel, tello_camera
from monoexplore.messages import CmdVel, FlightState, Header, Image

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class TelloConfig:
    ports: TelloPorts = field(default_factory=TelloPorts)
    rc_scale: RcScale = field(default_factory=RcScale)
    rc_rate_hz: float = 20.0
    camera_latency_s: float = 0.1  # arrival minus capture (*check*: measure on hardware)
    state_latency_s: float = 0.03
    hover_after_s: float = 0.5
    land_after_s: float = 3.0
    takeoff_timeout_s: float = 20.0  # djitellopy waits 20 s
    connect_timeout_s: float = 10.0  # `command` repeated each second until then; `streamon`

    def __post_init__(self) -> None:
        if not 5.0 <= self.rc_rate_hz <= 100.0:
            raise ConfigError(f"tello rc_rate_hz must be in [5, 100], got {self.rc_rate_hz}")
        if not 0.0 < self.hover_after_s < self.land_after_s:
            raise ConfigError("tello: need 0 < hover_after_s < land_after_s")


class TelloDrone(WallClockDrone):
    """A Tello at ``host`` (the real one is 192.168.10.1; an emulator anywhere)."""

    def __init__(self, host: str = "192.168.10.1", config: TelloConfig | None = None,
                 camera: CameraModel | None = None, bind_host: str = "") -> None:
        self.config = cfg = config or TelloConfig()
        super().__init__(camera or tello_camera())
        self.client = TelloClient(host, cfg.ports, bind_host=bind_host)
        try:
            self._connect(cfg.connect_timeout_s)
            self.client.command_ok("streamon", cfg.connect_timeout_s)
        except TelloLinkError:
            self.client.close()
            raise
        self._sticks = (0, 0, 0, 0)
        self._state = FlightState.LANDED
        self._lock = threading.Lock()
        self._seq = {"navdata": 0, "altimeter": 0, "camera": 0}
        self._stop = threading.Event()
        self.link_lost = False
        self._blind_landing = False  # `land` sent without waiting for its reply
        self._sender = threading.Thread(target=self._send_loop, name="tello-rc", daemon=True)
        self._sender.start()

    # --- the Drone protocol ------------------------------------------------------------------

    def takeoff(self) -> None:
        with self._lock:
            if self._state is not FlightState.LANDED:
                return
            self._state = FlightState.TAKING_OFF
        self._async("takeoff", self.config.takeoff_timeout_s, FlightState.HOVERING,
                    FlightState.LANDED)

    def land(self) -> None:
        with self._lock:
            if self._state in (FlightState.LANDED, FlightState.LANDING):
                return
            self._state = FlightState.LANDING
            self._sticks = (0, 0, 0, 0)
        self._async("land", self.config.takeoff_timeout_s, FlightState.LANDED, None)

    def emergency(self) -> None:
        self.client.send_nowait("emergency")  # may not reply
        with self._lock:
            self._state, self._sticks = FlightState.LANDED, (0, 0, 0, 0)

    def send(self, cmd: CmdVel) -> None:
        with self._lock:
            self._sticks = rc_from_cmd(cmd, self.config.rc_scale)

    def poll(self) -> list[SensorMessage]:
        """What arrived since the last call, in arrival order."""
        offset = time.monotonic_ns() - self._clock.now_ns()  # arrival times -> this clock
        cfg = self.config
        out: list[tuple[int, SensorMessage]] = []
        with self._lock:
            state = self._state
            if state in (FlightState.FLYING, FlightState.HOVERING):
                state = FlightState.HOVERING if self._sticks == (0, 0, 0, 0) else (
                    FlightState.FLYING)
        samples = self.client.states()
        if samples and self._blind_landing and samples[-1].state.h_cm <= 0.0 and (
                samples[-1].state.vgz == 0):
            with self._lock:  # a landing sent without a reply (link loss): on the ground
                if self._state is FlightState.LANDING:
                    self._state = state = FlightState.LANDED
                    self._blind_landing = False
        for s in samples:
            t = s.arrival_ns - offset
            stamp = t - int(cfg.state_latency_s * 1e9)
            out.append((t, navdata_from_state(s.state, self._header("navdata", stamp,
                                                                    "base_link"), state)))
            out.append((t, altimeter_from_state(s.state, self._header("altimeter", stamp,
                                                                      "base_link"))))
        f = self.client.take_frame()
        if f is not None:
            t = f.arrival_ns - offset
            out.append((t, Image(self._header("camera", t - int(cfg.camera_latency_s * 1e9),
                                              "camera"), f.image)))
        out.sort(key=lambda p: p[0])
        return [m for _, m in out]

    def close(self) -> None:
        """Land if airborne (and wait for it, bounded), then stop the threads and sockets."""
        with self._lock:
            airborne = self._state not in (FlightState.LANDED,)
        if airborne:
            try:
                self.client.command_ok("land", self.config.takeoff_timeout_s)
            except TelloLinkError as exc:
                log.warning("tello: landing on close: %s", exc)
        self._stop.set()
        self._sender.join(timeout=1.0)
        with contextlib.suppress(TelloLinkError):  # the drone may be off already
            self.client.command("streamoff", 1.0)
        self.client.close()

    # --- inside ------------------------------------------------------------------------------

    def _connect(self, timeout_s: float) -> None:
        """``command`` (idempotent: safe to repeat) once a second until a reply or
        ``timeout_s``: a datagram lost on the Wi-Fi, or a drone still booting, is not an
        error yet."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.client.command_ok("command", min(1.0, max(0.05, deadline - time.monotonic())))
                return
            except TelloLinkError as exc:
                if time.monotonic() >= deadline:
                    raise TelloLinkError(f"no Tello answers at {self.client.host}:"
                                         f"{self.client.ports.command} ({exc})") from None

    def _header(self, topic: str, stamp_ns: int, frame_id: str) -> Header:
        self._seq[topic] += 1
        return Header(self._seq[topic], max(0, stamp_ns), frame_id)

    def _async(self, text: str, timeout_s: float, ok_state: FlightState,
               fail_state: FlightState | None) -> None:
        def run() -> None:
            try:
                self.client.command_ok(text, timeout_s)
            except TelloLinkError as exc:
                log.warning("tello %s failed: %s", text, exc)
                self._event(f"{text}_failed")
                if fail_state is not None:
                    with self._lock:
                        self._state = fail_state
                return
            with self._lock:
                self._state = ok_state

        threading.Thread(target=run, name=f"tello-{text}", daemon=True).start()

    def _send_loop(self) -> None:
        cfg = self.config
        period = 1.0 / cfg.rc_rate_hz
        next_land = 0.0
        while not self._stop.wait(period):
            last = self.client.last_state_ns
            silent_s = (time.monotonic_ns() - last) * 1e-9 if last is not None else 0.0
            with self._lock:
                sticks, state = self._sticks, self._state
            airborne = state in (FlightState.FLYING, FlightState.HOVERING,
                                 FlightState.TAKING_OFF) or (
                state is FlightState.LANDING and self._blind_landing)  # resend `land`
            if silent_s > cfg.hover_after_s:
                if not self.link_lost:
                    self.link_lost = True
                    self._event("link_lost")
                    log.warning("tello: no state for %.1f s: hovering", silent_s)
                sticks = (0, 0, 0, 0)
                if airborne and silent_s > cfg.land_after_s and time.monotonic() > next_land:
                    next_land = time.monotonic() + 1.0
                    (log.debug if self._blind_landing else log.warning)(  # resent each second
                        "tello: link lost for %.1f s: landing", silent_s)
                    self._event("link_lost_landing")
                    self.client.send_nowait("land")
                    with self._lock:
                        self._state = FlightState.LANDING
                        self._blind_landing = True
            elif self.link_lost:
                self.link_lost = False
                self._event("link_back")
            self.client.rc(sticks)


class TelloDiagnostics(LinkDiagnostics):
    """The Tello client's counters and decode times, and the command round trip (a
    ``battery?`` query)."""

    __slots__ = ()
    _stats: TelloClient

    def __init__(self, drone: TelloDrone) -> None:
        super().__init__(drone.client)

    def round_trip_ms(self, n: int = 5) -> list[float]:
        out = []
        for _ in range(n):
            t = time.perf_counter()
            self._stats.command("battery?", 2.0)
            out.append((time.perf_counter() - t) * 1e3)
        return out
