"""``monoexplore emulate ardrone``: our simulator on the wall clock behind the AR.Drone 2.0
protocol. AT commands on UDP (sequence rule, float-as-int32, several per datagram, CR or LF),
navdata on UDP to whoever sent a datagram to the navdata port (header, state bits, demo and
physical-measures options, checksum; 15 Hz in demo mode, every physics navdata sample --
200 Hz -- in full mode), PaVE-framed H.264 on TCP (640 x 360 shown, 640 x 368 encoded, IDR
every 15 frames with SPS and PPS in front). The 2 s com watchdog: 50 ms without a command
sets state bit 30, 2 s lands a flying drone. ``AT*CONFIG`` sets the ack bit until
``AT*CTRL=5``. The vehicle is the simulated AR.Drone itself (its camera, dynamics, sensors).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import socket
import time
from pathlib import Path
from typing import Any

from monoexplore.backends.ardrone.protocol import (
    FRAME_IDR,
    FRAME_P,
    REF_EMERGENCY,
    REF_TAKEOFF,
    STATE_BOOTSTRAP,
    STATE_COM_WATCHDOG,
    STATE_COMMAND_ACK,
    STATE_EMERGENCY,
    STATE_FLYING,
    STATE_NAVDATA_DEMO,
    STATE_VBAT_LOW,
    ArdronePorts,
    ArdroneProtocolError,
    AtSequencer,
    PaveHeader,
    cmd_from_pcmd,
    i2f,
    pack_navdata,
    pack_pave,
    packet_from_navdata,
    parse_at,
)
from monoexplore.backends.h264 import nal_type, nal_units
from monoexplore.emulate.link import (
    H264Encoder,
    LinkFaults,
    Outbox,
    TruthLog,
    WallClockLoop,
    truth_summary,
)
from monoexplore.errors import ConfigError
from monoexplore.messages import CmdVel, FlightState, Image, Navdata

log = logging.getLogger(__name__)

WATCHDOG_BIT_S = 0.05  # without a command: state bit 30
WATCHDOG_LAND_S = 2.0  # general:com_watchdog
DEMO_PERIOD_S = 1.0 / 15.0


class ArdroneEmulator(WallClockLoop):
    """The simulator in ``room`` flying on the wall clock behind the AR.Drone protocol."""

    def __init__(self, room: Any, seed: int = 1, host: str = "127.0.0.1",
                 ports: ArdronePorts | None = None, faults: LinkFaults | None = None,
                 truth_log: Path | None = None) -> None:
        from monoexplore.backends import open_backend
        from monoexplore.sim.drone import SimConfig

        self.ports, self.faults = ports or ArdronePorts(), faults or LinkFaults()
        self._backend = open_backend("sim", room, seed,
                                     sim_config=dataclasses.replace(SimConfig(),
                                                                    render_worker=True))
        self.sim, self.truth = self._backend.drone, self._backend.truth
        socks = []
        try:
            self.at_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(self.at_sock)
            self.at_sock.bind((host, self.ports.at))
            self.nav_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(self.nav_sock)
            self.nav_sock.bind((host, self.ports.navdata))
            self.video_listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            socks.append(self.video_listen)
            self.video_listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.video_listen.bind((host, self.ports.video))
            self.video_listen.listen(1)
        except OSError as exc:
            for s in socks:
                s.close()
            self._backend.close()
            raise ConfigError(f"ardrone emulator: cannot listen on {host} ports "
                              f"{self.ports}: {exc.strerror} (in use?)") from exc
        for s in socks:
            s.setblocking(False)
        self.host = host
        self.outbox = Outbox(self.nav_sock, self.faults)
        self.nav_client: tuple[str, int] | None = None
        self.video_client: socket.socket | None = None
        self._video_pending = bytearray()
        self.seq = AtSequencer()
        self.demo, self.ack, self.bootstrap = True, False, True
        self._takeoff_bit = self._emergency_bit = False
        self._last_at_s = 0.0
        self._nav_seq = 0
        self._next_demo_s = 0.0
        self._encoder: H264Encoder | None = None
        self._frame_no = 0
        self._t0 = 0.0
        self.counters = {"at": 0, "at_dropped": 0, "at_errors": 0, "navdata": 0, "frames": 0,
                         "watchdog_landings": 0, "video_bytes_dropped": 0}
        self.truth_log = TruthLog(truth_log, self.truth, self.summary)

    def _after_step(self, now: float) -> None:
        self._watchdog(now)
        self._write_video()
        self.outbox.flush(time.monotonic_ns())
        self.truth_log.sample(now)

    # --- inputs --------------------------------------------------------------------------------

    def _receive(self, now: float) -> None:
        while True:
            try:
                data, addr = self.nav_sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError, OSError):
                break
            self.nav_client = addr  # any datagram to the navdata port starts navdata
        while True:
            try:
                data, _ = self.at_sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError, OSError):
                break
            try:
                cmds = parse_at(data)
            except (ArdroneProtocolError, UnicodeDecodeError) as exc:
                self.counters["at_errors"] += 1
                log.debug("ardrone emulator: %s", exc)
                continue
            for c in cmds:
                if not self.seq.accept(c.seq):
                    self.counters["at_dropped"] += 1
                    continue
                self._last_at_s = now
                self.counters["at"] += 1
                try:
                    self._handle(c.name, c.args, c.ints if c.name in ("REF", "PCMD") else None)
                except ArdroneProtocolError:
                    self.counters["at_errors"] += 1
        if self.video_client is None:
            try:
                conn, _ = self.video_listen.accept()
                conn.setblocking(False)
                self.video_client = conn
                self._encoder = None  # a new client starts on an IDR
            except (BlockingIOError, OSError):
                pass

    def _handle(self, name: str, args: tuple[str, ...], ints: Any) -> None:
        fs = self.truth.flight_state
        airborne = fs in (FlightState.TAKING_OFF, FlightState.FLYING, FlightState.HOVERING)
        if name == "REF":
            (v,) = ints()
            takeoff, emergency = bool(v & REF_TAKEOFF), bool(v & REF_EMERGENCY)
            if emergency and not self._emergency_bit and airborne:
                self.sim.emergency()  # the bit's rising edge toggles the emergency
            elif takeoff and fs is FlightState.LANDED:
                self.sim.send(CmdVel())
                self.sim.takeoff()
            elif not takeoff and airborne and self._takeoff_bit:
                self.sim.send(CmdVel())
                self.sim.land()
            self._takeoff_bit, self._emergency_bit = takeoff, emergency
        elif name == "PCMD":
            vals = ints()
            if len(vals) != 5:
                raise ArdroneProtocolError("PCMD takes flag, roll, pitch, gaz, yaw")
            if airborne:
                self.sim.send(cmd_from_pcmd(vals[0], *(i2f(x) for x in vals[1:])))
        elif name == "CONFIG":
            if len(args) == 2 and args[0] == "general:navdata_demo":
                self.demo = args[1].upper() == "TRUE"
                self.bootstrap = False
            self.ack = True
        elif name == "CTRL" and args[:1] == ("5",):
            self.ack = False

    # --- outputs -------------------------------------------------------------------------------

    def _state_bits(self, now: float) -> int:
        fs = self.truth.flight_state
        bits = 0
        if fs in (FlightState.TAKING_OFF, FlightState.FLYING, FlightState.HOVERING,
                  FlightState.LANDING):
            bits |= 1 << STATE_FLYING
        if fs in (FlightState.EMERGENCY, FlightState.CRASHED):
            bits |= 1 << STATE_EMERGENCY
        if self.ack:
            bits |= 1 << STATE_COMMAND_ACK
        if self.demo:
            bits |= 1 << STATE_NAVDATA_DEMO
        if self.bootstrap:
            bits |= 1 << STATE_BOOTSTRAP
        if self.truth.battery_pct < 20:
            bits |= 1 << STATE_VBAT_LOW
        if now - self._last_at_s > WATCHDOG_BIT_S:
            bits |= 1 << STATE_COM_WATCHDOG
        return bits

    def _on_sensor(self, m: object, now: float) -> None:
        if isinstance(m, Navdata):
            if self.nav_client is None:
                return
            if self.demo:
                if now < self._next_demo_s:
                    return
                self._next_demo_s = max(self._next_demo_s + DEMO_PERIOD_S, now - DEMO_PERIOD_S)
            self._nav_seq += 1
            p = packet_from_navdata(m, self._state_bits(now), self._nav_seq, self._frame_no)
            if self.demo:
                p = dataclasses.replace(p, accs_mg=None, gyros_dps=None)
            self.outbox.put(pack_navdata(p), self.nav_client, time.monotonic_ns())
            self.counters["navdata"] += 1
        elif isinstance(m, Image) and self.video_client is not None:
            if self._encoder is None:
                self._encoder = H264Encoder(m.width, m.height, 30.0, gop=15)
            for au in self.stamped(self._encoder.encode(m.data), m.header.stamp_ns):
                nals = list(nal_units(au))
                idr = any(nal_type(n) == 5 for n in nals)
                sps = sum(len(n) for n in nals if nal_type(n) == 7)
                pps = sum(len(n) for n in nals if nal_type(n) == 8)
                self._frame_no += 1
                h = PaveHeader(len(au), self._frame_no, int(now * 1000),
                               FRAME_IDR if idr else FRAME_P,
                               (m.width, (m.height + 15) // 16 * 16), (m.width, m.height),
                               sps_size=sps, pps_size=pps)
                if len(self._video_pending) > 4_000_000:  # a client that does not read
                    self.counters["video_bytes_dropped"] += len(self._video_pending)
                    self._video_pending.clear()
                self._video_pending += pack_pave(h, au)
                self.counters["frames"] += 1

    def _write_video(self) -> None:
        c = self.video_client
        if c is None or not self._video_pending:
            return
        try:
            n = c.send(self._video_pending)
            del self._video_pending[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:  # the client went away
            with contextlib.suppress(OSError):
                c.close()
            self.video_client = None
            self._video_pending.clear()

    def _watchdog(self, now: float) -> None:
        fs = self.truth.flight_state
        if (fs in (FlightState.FLYING, FlightState.HOVERING, FlightState.TAKING_OFF)
                and self._last_at_s > 0 and now - self._last_at_s > WATCHDOG_LAND_S):
            log.warning("ardrone emulator: %.0f s without a command: landing", WATCHDOG_LAND_S)
            self.counters["watchdog_landings"] += 1
            self.sim.send(CmdVel())
            self.sim.land()
            self._last_at_s = now

    def summary(self) -> dict[str, object]:
        return {**truth_summary(self.truth), "navdata_lost": self.outbox.lost, **self.counters}

    def _finish(self) -> None:
        self.truth_log.close()

    def close(self) -> None:
        self._finish()
        for s in (self.at_sock, self.nav_sock, self.video_listen, self.video_client):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        self._backend.close()
