"""The AR.Drone 2.0 behind the ``Drone`` protocol, on the wall clock: its own sockets (AT
commands UDP, navdata UDP, video TCP; ports configurable), a navdata thread, a video thread
that reads PaVE frames and decodes them with PyAV keeping only the newest picture, and an AT
thread that sends every 30 ms (REF, the current PCMD, COMWDG) -- the drone's 2 s com
watchdog lands it when that stops.

Set-up as the SDK wants it: ``AT*CONFIG general:navdata_demo FALSE`` (full navdata, 200 Hz,
which tum_ardrone needs) acknowledged with ``AT*CTRL=5`` until the ack bit clears, and
``AT*FTRIM`` on the ground before take-off. The flight state is the drone's own (navdata
``ctrl_state``). Link loss: no navdata for ``hover_after_s`` -> PCMD hover, event
``link_lost``; the drone's watchdog does the rest (2 s without commands: it lands itself).
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from monoexplore.backends.ardrone.protocol import (
    STATE_COMMAND_ACK,
    ArdronePorts,
    ArdroneProtocolError,
    NavdataPacket,
    PaveReader,
    altimeter_from_packet,
    at,
    at_pcmd,
    at_ref,
    navdata_from_packet,
    parse_navdata,
)
from monoexplore.backends.h264 import capture_stamp, latency_ms
from monoexplore.backends.wallclock import LinkDiagnostics, WallClockDrone
from monoexplore.drone.interface import SensorMessage
from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.camera import CameraModel, ardrone_front_camera
from monoexplore.messages import CmdVel, Header, Image

log = logging.getLogger(__name__)


class ArdroneLinkError(MonoexploreError):
    """No navdata, no video connection, or a refused configuration."""


@dataclass(frozen=True, slots=True)
class ArdroneConfig:
    ports: ArdronePorts = field(default_factory=ArdronePorts)
    at_period_s: float = 0.03  # the SDK sends every 30 ms
    camera_latency_s: float = 0.075  # tum_ardrone's assumed video delay
    navdata_latency_s: float = 0.04  # tum_ardrone's navdata XYZ delay
    hover_after_s: float = 0.3
    connect_timeout_s: float = 10.0
    full_navdata: bool = True  # navdata_demo FALSE: 200 Hz

    def __post_init__(self) -> None:
        if not 0.005 <= self.at_period_s <= 0.1:
            raise ConfigError(f"ardrone at_period_s must be in [0.005, 0.1], got "
                              f"{self.at_period_s}")


class ArdroneDrone(WallClockDrone):
    """An AR.Drone 2.0 at ``host`` (the real one is 192.168.1.1)."""

    def __init__(self, host: str = "192.168.1.1", config: ArdroneConfig | None = None,
                 camera: CameraModel | None = None) -> None:
        self.config = config or ArdroneConfig()
        self.host = host
        # the simulated AR.Drone's calibration; a real unit's comes from `calibrate`
        super().__init__(camera or ardrone_front_camera())
        self._lock = threading.Lock()
        self._seq = 0
        self._cmd = CmdVel()
        self._takeoff = False
        self._emergency_toggle = 0  # REF sends left with the emergency bit set
        self._stop = threading.Event()
        self._navs: deque[tuple[int, NavdataPacket]] = deque(maxlen=1024)
        self._frame: tuple[int, np.ndarray] | None = None
        self.last_nav: NavdataPacket | None = None
        self.last_nav_ns: int | None = None
        self.link_lost = False
        self.events: list[tuple[int, str]] = []
        self._drained = 0
        self.counters = {"navdata": 0, "bad_navdata": 0, "old_navdata": 0, "frames": 0,
                         "frames_replaced": 0, "decode_errors": 0}
        self.decode_ms: deque[float] = deque(maxlen=1000)
        # (issue 15) per frame an emulator stamped: (capture -> decoded, sent -> decoded) ms
        self.latency_ms: deque[tuple[float, float]] = deque(maxlen=1000)
        self._hseq = {"navdata": 0, "altimeter": 0, "camera": 0}
        self._at = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._nav = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._nav.bind(("", 0))
        self._nav.settimeout(0.2)
        self._video: socket.socket | None = None
        try:
            self._connect()
        except BaseException:
            self._close_sockets()
            raise
        self._threads = [threading.Thread(target=f, name=n, daemon=True) for f, n in (
            (self._nav_loop, "ardrone-navdata"), (self._video_loop, "ardrone-video"),
            (self._at_loop, "ardrone-at"))]
        for t in self._threads:
            t.start()

    # --- set-up --------------------------------------------------------------------------------

    def _send_at(self, *commands: str) -> None:
        try:
            self._at.sendto("".join(commands).encode("ascii"), (self.host, self.config.ports.at))
        except OSError as exc:
            log.debug("ardrone: AT not sent: %s", exc)

    def _next(self) -> int:
        with self._lock:
            self._seq += 1
            return self._seq

    def _connect(self) -> None:
        cfg, deadline = self.config, time.monotonic() + self.config.connect_timeout_s
        packet = None
        while packet is None:  # navdata starts with any small datagram to its port
            self._nav.sendto(b"\x01\x00\x00\x00", (self.host, cfg.ports.navdata))
            try:
                data, _ = self._nav.recvfrom(65535)
                packet = parse_navdata(data)
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise ArdroneLinkError(f"no AR.Drone navdata from {self.host}:"
                                           f"{cfg.ports.navdata} in {cfg.connect_timeout_s:g} s"
                                           ) from None
            except ArdroneProtocolError as exc:
                log.debug("ardrone: bad navdata while connecting: %s", exc)
        demo = "FALSE" if cfg.full_navdata else "TRUE"
        while True:  # CONFIG, then CTRL 5 until the ack bit clears
            self._send_at(at("CONFIG", self._next(), "general:navdata_demo", demo))
            try:
                data, _ = self._nav.recvfrom(65535)
                p = parse_navdata(data)
            except (TimeoutError, ArdroneProtocolError):
                p = None
            if p is not None and p.bit(STATE_COMMAND_ACK):
                self._send_at(at("CTRL", self._next(), 5, 0))
                break
            if time.monotonic() > deadline:
                raise ArdroneLinkError("the AR.Drone did not acknowledge its configuration")
        self._send_at(at("FTRIM", self._next()))
        try:
            self._video = socket.create_connection((self.host, cfg.ports.video),
                                                   timeout=max(0.5, deadline - time.monotonic()))
        except OSError as exc:
            raise ArdroneLinkError(f"no AR.Drone video at {self.host}:{cfg.ports.video}: "
                                   f"{exc}") from None
        self._video.settimeout(0.2)

    # --- the Drone protocol ------------------------------------------------------------------

    def takeoff(self) -> None:
        with self._lock:
            self._takeoff, self._cmd = True, CmdVel()

    def land(self) -> None:
        with self._lock:
            self._takeoff, self._cmd = False, CmdVel()

    def emergency(self) -> None:
        with self._lock:
            self._takeoff, self._cmd = False, CmdVel()
            self._emergency_toggle = 3  # a few REFs with bit 8: motors off

    def send(self, cmd: CmdVel) -> None:
        with self._lock:
            self._cmd = cmd

    def poll(self) -> list[SensorMessage]:
        offset = time.monotonic_ns() - self._clock.now_ns()
        cfg, out = self.config, []
        while self._navs:
            arrival, p = self._navs.popleft()
            t = arrival - offset
            stamp = max(0, t - int(cfg.navdata_latency_s * 1e9))
            out.append((t, navdata_from_packet(p, self._header("navdata", stamp, "base_link"))))
            out.append((t, altimeter_from_packet(p, self._header("altimeter", stamp,
                                                                 "base_link"))))
        with self._lock:
            f, self._frame = self._frame, None
        if f is not None:
            t = f[0] - offset
            out.append((t, Image(self._header("camera", max(0, t - int(
                cfg.camera_latency_s * 1e9)), "camera"), f[1])))
        out.sort(key=lambda p: p[0])
        return [m for _, m in out]

    def close(self) -> None:
        """Land (REF without the take-off bit for up to 5 s while the drone says it flies),
        then stop the threads and close the sockets."""
        self.land()
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end and self.last_nav is not None and self.last_nav.major in (
                3, 4, 6, 7):
            time.sleep(0.05)
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        self._close_sockets()

    # --- threads -----------------------------------------------------------------------------

    def _header(self, topic: str, stamp_ns: int, frame_id: str) -> Header:
        self._hseq[topic] += 1
        return Header(self._hseq[topic], stamp_ns, frame_id)

    def _nav_loop(self) -> None:
        last_seq = -1
        while not self._stop.is_set():
            try:
                data, _ = self._nav.recvfrom(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic_ns()
            try:
                p = parse_navdata(data)
            except ArdroneProtocolError as exc:
                self.counters["bad_navdata"] += 1
                log.debug("ardrone: dropped navdata: %s", exc)
                continue
            if p.sequence <= last_seq and p.sequence != 1:  # late or repeated: drop
                self.counters["old_navdata"] += 1
                continue
            last_seq = p.sequence
            self.counters["navdata"] += 1
            self.last_nav, self.last_nav_ns = p, now
            self._navs.append((now, p))

    def _video_loop(self) -> None:
        import av

        codec = av.CodecContext.create("h264", "r")
        reader = PaveReader()
        sock = self._video
        while not self._stop.is_set() and sock is not None:
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                log.warning("ardrone: the video connection closed")
                return
            for _h, payload in reader.feed(data):
                now = time.monotonic_ns()
                t0 = time.perf_counter()
                stamp = capture_stamp(payload)
                try:
                    frames = codec.decode(av.Packet(payload))
                except av.error.FFmpegError:
                    self.counters["decode_errors"] += 1
                    continue
                for fr in frames:
                    img = fr.to_ndarray(format="gray")
                    self.decode_ms.append((time.perf_counter() - t0) * 1e3)
                    if stamp is not None:
                        self.latency_ms.append(latency_ms(stamp))
                    with self._lock:
                        if self._frame is not None:
                            self.counters["frames_replaced"] += 1
                        self._frame = (now, img)
                    self.counters["frames"] += 1

    def _at_loop(self) -> None:
        cfg = self.config
        while not self._stop.wait(cfg.at_period_s):
            last = self.last_nav_ns
            silent = (time.monotonic_ns() - last) * 1e-9 if last is not None else 0.0
            with self._lock:
                cmd, takeoff = self._cmd, self._takeoff
                emergency = self._emergency_toggle > 0
                self._emergency_toggle = max(0, self._emergency_toggle - 1)
            if silent > cfg.hover_after_s:
                if not self.link_lost:
                    self.link_lost = True
                    self._event("link_lost")
                    log.warning("ardrone: no navdata for %.1f s: hovering", silent)
                cmd = CmdVel()
            elif self.link_lost:
                self.link_lost = False
                self._event("link_back")
            self._send_at(at_ref(self._next(), takeoff, emergency), at_pcmd(self._next(), cmd),
                          at("COMWDG", self._next()))

    def _close_sockets(self) -> None:
        for s in (self._at, self._nav, self._video):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()


class ArdroneDiagnostics(LinkDiagnostics):
    """The AR.Drone's link counters and decode times; it has no query/reply channel, so its
    round trip is not measured."""

    __slots__ = ()

    def __init__(self, drone: ArdroneDrone) -> None:
        super().__init__(drone)
