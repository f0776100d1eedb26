"""``monoexplore emulate tello``: our simulator on the wall clock behind the Tello SDK 2.0
protocol, so that the Tello backend (and clients we did not write) can be tested without a
drone. UDP on ``host``: commands and replies on the command port; the ``key:value;`` state
string at 10 Hz to the client's state port after ``command``; 960x720 H.264 (libx264 through
PyAV, SPS/PPS before every IDR) in 1460-byte datagrams to its video port after ``streamon``;
auto-land after 15 s without any command. Link faults (loss, delay, jitter, reordering) can be
injected on everything the emulator sends.

The drone under the protocol is the simulated AR.Drone-like vehicle (its dynamics, sensors
and inner controller) with the Tello's camera calibration; ``rc`` sticks map to its
normalised command by :func:`~monoexplore.backends.tello.protocol.cmd_from_rc`. The camera is
mounted level (the real Tello's is pitched down ~12 deg: not modelled yet). The emulator
writes its own ground-truth log (TUM trajectory + a JSON summary) for scoring.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import socket
import time
from pathlib import Path
from typing import Any

from monoexplore.backends.tello.protocol import (
    TelloPorts,
    TelloProtocolError,
    cmd_from_rc,
    format_state,
    packetize,
    parse_rc,
    state_from_navdata,
    tof_cm_from_range,
)
from monoexplore.emulate.link import (
    H264Encoder,
    LinkFaults,
    Outbox,
    TruthLog,
    WallClockLoop,
    truth_summary,
)
from monoexplore.errors import ConfigError
from monoexplore.geometry.camera import CameraModel, tello_camera
from monoexplore.messages import Altimeter, CmdVel, FlightState, Image, Navdata

log = logging.getLogger(__name__)

AUTO_LAND_S = 15.0  # the Tello lands after this long without any command
STATE_PERIOD_S = 0.1  # ~10 Hz


class TelloEmulator(WallClockLoop):
    """The simulator in ``room`` flying on the wall clock behind the Tello protocol."""

    def __init__(self, room: Any, seed: int = 1, host: str = "127.0.0.1",
                 ports: TelloPorts | None = None, faults: LinkFaults | None = None,
                 fps: float = 30.0, camera: CameraModel | None = None,
                 truth_log: Path | None = None, client_host: str | None = None) -> None:
        from monoexplore.backends import open_backend
        from monoexplore.backends.registry import (
            TELLO_CAMERA_OFFSET_M,
            TELLO_CAMERA_PITCH_DOWN_RAD,
        )
        from monoexplore.sim.drone import SimConfig

        if not (math.isfinite(fps) and 1.0 <= fps <= 30.0):
            raise ConfigError(f"--fps must be in [1, 30], got {fps}")
        self.ports, self.faults = ports or TelloPorts(), faults or LinkFaults()
        self.camera = camera or tello_camera()
        base = SimConfig()
        # rendering in the worker process: any thread may run the emulator (an OpenGL
        # context belongs to the thread that made it), and frames render beside the physics
        # the Tello's camera mount (issue 15): in the nose, pitched down ~12 deg
        sensors = dataclasses.replace(base.sensors, camera_rate_hz=float(fps),
                                      camera_offset_body_m=TELLO_CAMERA_OFFSET_M,
                                      camera_pitch_down_rad=TELLO_CAMERA_PITCH_DOWN_RAD)
        cfg = dataclasses.replace(base, camera=self.camera, render_worker=True, sensors=sensors)
        self._backend = open_backend("sim", room, seed, sim_config=cfg)
        self.sim = self._backend.drone  # the Drone protocol; its truth beside it
        self.truth = self._backend.truth
        self.fps = fps
        self.cmd_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.cmd_sock.bind((host, self.ports.command))
        except OSError as exc:
            self._backend.close()
            raise ConfigError(f"cannot listen on UDP {host}:{self.ports.command}: "
                              f"{exc.strerror} (port in use?)") from exc
        self.cmd_sock.setblocking(False)
        self.address = self.cmd_sock.getsockname()
        self.out_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.out_sock.bind((host, 0))
        self.outbox = Outbox(self.out_sock, self.faults)
        self.replies = Outbox(self.cmd_sock, LinkFaults(delay_ms=self.faults.delay_ms,
                                                          jitter_ms=self.faults.jitter_ms))
        self.client_host = client_host  # None: whoever sent `command`
        self.client: str | None = None
        self.sdk = self.stream = False
        self._encoder: H264Encoder | None = None
        self._pending: list[tuple[str, tuple[str, int], float]] = []  # (wait-for, addr, deadline)
        self._nav: Navdata | None = None
        self._alt: Altimeter | None = None
        self._last_cmd_s = 0.0
        self._t0 = 0.0
        self._next_state_s = 0.0
        self._motor_s = 0.0
        self._start_z = float(self.truth.position[2])
        self.counters = {"commands": 0, "rc": 0, "frames": 0, "video_datagrams": 0,
                         "states": 0, "auto_landings": 0, "errors": 0}
        self.truth_log = TruthLog(truth_log, self.truth, self.summary)

    # --- the loop ----------------------------------------------------------------------------

    def _receive(self, now: float) -> None:
        while True:
            try:
                data, addr = self.cmd_sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            try:
                text = data.decode("ascii").strip()
            except UnicodeDecodeError:
                self._reply("error", addr)
                continue
            self._handle(text, addr, now)

    def _reply(self, text: str, addr: tuple[str, int]) -> None:
        self.replies.put(text.encode("ascii"), addr, time.monotonic_ns())

    def _handle(self, text: str, addr: tuple[str, int], now: float) -> None:
        self.counters["commands"] += 1
        self._last_cmd_s = now
        if text == "command":
            self.sdk, self.client = True, self.client_host or addr[0]
            self._reply("ok", addr)
            return
        if not self.sdk:
            return  # a Tello ignores everything before `command`
        fs = self.truth.flight_state
        airborne = fs in (FlightState.FLYING, FlightState.HOVERING, FlightState.TAKING_OFF)
        if text.startswith("rc"):
            try:
                sticks = parse_rc(text)
            except TelloProtocolError:
                self.counters["errors"] += 1
                self._reply("error", addr)
                return
            self.counters["rc"] += 1
            self.sim.send(cmd_from_rc(*sticks))
            return
        if text == "takeoff":
            if fs is FlightState.LANDED:
                self.sim.send(CmdVel())
                self.sim.takeoff()
                self._pending.append(("airborne", addr, now + 20.0))
            else:
                self._reply("error", addr)
        elif text == "land":
            if airborne:
                self.sim.send(CmdVel())
                self.sim.land()
                self._pending.append(("landed", addr, now + 20.0))
            else:
                self._reply("error", addr)
        elif text == "emergency":
            self.sim.emergency()
            self._reply("ok", addr)
        elif text == "stop":
            self.sim.send(CmdVel())
            self._reply("ok", addr)
        elif text in ("streamon", "streamoff"):
            self.stream = text == "streamon"
            self._reply("ok", addr)
        elif text.startswith("speed "):
            try:
                ok = 10 <= float(text.split()[1]) <= 100
            except (ValueError, IndexError):
                ok = False
            self._reply("ok" if ok else "error", addr)
        elif text.endswith("?"):
            self._reply(self._query(text[:-1]), addr)
        else:
            self.counters["errors"] += 1
            self._reply(f"unknown command: {text}" if text.split()[0] not in (
                "forward", "back", "left", "right", "up", "down", "cw", "ccw", "go", "flip",
                "curve", "wifi") else "error Not supported by the emulator", addr)

    def _query(self, q: str) -> str:
        n = self._nav
        if q == "battery":
            return f"{round(self.truth.battery_pct)}"
        if q == "height":
            return f"{round(self._height_cm() / 10)}dm"
        if q == "tof":
            return f"{round(tof_cm_from_range(self._range_m()) * 10)}mm"
        if q == "time":
            return f"{round(self._motor_s)}s"
        if q == "attitude" and n is not None:
            s = state_from_navdata(n, 0.0)
            return f"pitch:{round(s.pitch_deg)};roll:{round(s.roll_deg)};yaw:{round(s.yaw_deg)};"
        if q == "sdk":
            return "20"
        if q == "sn":
            return "0TQEMULATOR0001"
        return "error"

    def _height_cm(self) -> float:
        return 100.0 * max(0.0, float(self.truth.position[2]) - self._start_z)

    def _range_m(self) -> float:
        """The simulated ultrasound's last range: what the Tello's ToF would see."""
        return math.nan if self._alt is None else self._alt.range_m

    def _on_sensor(self, m: object, now: float) -> None:
        if isinstance(m, Navdata):
            self._nav = m
        elif isinstance(m, Altimeter):
            self._alt = m
        elif isinstance(m, Image) and self.stream and self.client is not None:
            if self._encoder is None:
                self._encoder = H264Encoder(m.width, m.height, self.fps)
            t = time.monotonic_ns()
            for au in self.stamped(self._encoder.encode(m.data), m.header.stamp_ns):
                for d in packetize(au):
                    self.outbox.put(d, (self.client, self.ports.video), t)
                    self.counters["video_datagrams"] += 1
            self.counters["frames"] += 1

    def _after_step(self, now: float) -> None:
        fs = self.truth.flight_state
        if fs in (FlightState.FLYING, FlightState.HOVERING):
            self._motor_s = now  # roughly: motors on since take-off
        keep = []
        for what, addr, deadline in self._pending:
            done = (fs in (FlightState.FLYING, FlightState.HOVERING) if what == "airborne"
                    else fs is FlightState.LANDED)
            if done:
                self._reply("ok", addr)
            elif now > deadline:
                self._reply("error", addr)
            else:
                keep.append((what, addr, deadline))
        self._pending = keep
        if (fs in (FlightState.FLYING, FlightState.HOVERING)
                and now - self._last_cmd_s > AUTO_LAND_S):
            log.warning("tello emulator: %.0f s without a command: auto-landing", AUTO_LAND_S)
            self.counters["auto_landings"] += 1
            self.sim.send(CmdVel())
            self.sim.land()
            self._last_cmd_s = now
        if self.sdk and self.client is not None and now >= self._next_state_s and (
                self._nav is not None):
            self._next_state_s = max(self._next_state_s + STATE_PERIOD_S, now - STATE_PERIOD_S)
            st = state_from_navdata(self._nav, self._height_cm(), self._motor_s,
                                    range_m=self._range_m())
            self.outbox.put(format_state(st), (self.client, self.ports.state),
                            time.monotonic_ns())
            self.counters["states"] += 1
        self.truth_log.sample(now)
        self.outbox.flush(time.monotonic_ns())
        self.replies.flush(time.monotonic_ns())

    def summary(self) -> dict[str, object]:
        return {**truth_summary(self.truth), "video_datagrams_lost": self.outbox.lost,
                **self.counters}

    def _finish(self) -> None:
        self.truth_log.close()

    def close(self) -> None:
        self._finish()
        for s in (self.cmd_sock, self.out_sock):
            with contextlib.suppress(OSError):
                s.close()
        self._backend.close()
