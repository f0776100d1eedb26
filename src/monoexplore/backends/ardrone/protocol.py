"""The Parrot AR.Drone 2.0 wire protocol as pure functions (no sockets): AT commands (with
the float-as-int32 encoding and the sequence rule), navdata packets (header, state bits, the
demo and physical-measures options, the checksum), PaVE video framing, and the conversions
between the drone's native frame and the stack's FLU messages.

Facts from ``../shared/HARDWARE.md`` (node-ar-drone, the SDK's ``navdata_common.h``, a real
capture, ardrone_autonomy). Native frame: x forward, y right, z down, yaw clockwise; pitch
positive nose up (``theta``), roll positive right side down (``phi``), angles in
millidegrees, altitude in mm, speeds in mm/s. ardrone_autonomy negates pitch, yaw, vy and vz
for ROS; so do we (*check* on hardware).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field

from monoexplore.errors import ConfigError
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Navdata

NAVDATA_PORT, VIDEO_PORT, AT_PORT = 5554, 5555, 5556
NAVDATA_HEADER = 0x55667788
#: AT*REF: the constant bits (18, 20, 22, 24, 28), take-off (bit 9), emergency (bit 8)
REF_BASE, REF_TAKEOFF, REF_EMERGENCY = 290717696, 1 << 9, 1 << 8
AT_MAX_CHARS = 1024
G = 9.80665

# navdata state bits (SDK ``navdata_common.h``)
STATE_FLYING, STATE_COMMAND_ACK, STATE_NAVDATA_DEMO, STATE_BOOTSTRAP = 0, 6, 10, 11
STATE_VBAT_LOW, STATE_COM_WATCHDOG, STATE_EMERGENCY = 15, 30, 31
# ctrl_state major values (the high 16 bits of the demo option's ctrl_state)
CTRL_DEFAULT, CTRL_INIT, CTRL_LANDED, CTRL_FLYING, CTRL_HOVERING = 0, 1, 2, 3, 4
CTRL_TEST, CTRL_TAKEOFF, CTRL_GOTOFIX, CTRL_LANDING, CTRL_LOOPING = 5, 6, 7, 8, 9
_CTRL_TO_FLIGHT = {CTRL_LANDED: FlightState.LANDED, CTRL_FLYING: FlightState.FLYING,
                   CTRL_HOVERING: FlightState.HOVERING, CTRL_TAKEOFF: FlightState.TAKING_OFF,
                   CTRL_LANDING: FlightState.LANDING, CTRL_GOTOFIX: FlightState.FLYING,
                   CTRL_DEFAULT: FlightState.LANDED, CTRL_INIT: FlightState.LANDED}
FLIGHT_TO_CTRL = {FlightState.LANDED: CTRL_LANDED, FlightState.TAKING_OFF: CTRL_TAKEOFF,
                  FlightState.FLYING: CTRL_FLYING, FlightState.HOVERING: CTRL_HOVERING,
                  FlightState.LANDING: CTRL_LANDING, FlightState.EMERGENCY: CTRL_LANDED,
                  FlightState.CRASHED: CTRL_LANDED}


class ArdroneProtocolError(ValueError):
    """Bytes that are not what the AR.Drone protocol says."""


@dataclass(frozen=True, slots=True)
class ArdronePorts:
    """navdata (UDP), video (TCP) and AT commands (UDP) on the drone."""

    navdata: int = NAVDATA_PORT
    video: int = VIDEO_PORT
    at: int = AT_PORT

    def __post_init__(self) -> None:
        for name in ("navdata", "video", "at"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 <= v <= 65535):
                raise ConfigError(f"ardrone port {name} must be 0..65535, got {v!r}")


# --- AT commands -----------------------------------------------------------------------------

def f2i(x: float) -> int:
    """A float sent as the int32 with the same bits (-0.8 -> -1085485875)."""
    return struct.unpack("<i", struct.pack("<f", float(x)))[0]


def i2f(i: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(i)))[0]


def at(name: str, seq: int, *args: int | float | str) -> str:
    """``AT*NAME=seq,args...\\r``: ints as they are, floats as :func:`f2i`, strings quoted."""
    parts = [str(int(seq))]
    for a in args:
        if isinstance(a, bool):
            parts.append(str(int(a)))
        elif isinstance(a, int):
            parts.append(str(a))
        elif isinstance(a, float):
            parts.append(str(f2i(a)))
        else:
            parts.append(f'"{a}"')
    return f"AT*{name}={','.join(parts)}\r"


def at_ref(seq: int, takeoff: bool, emergency: bool = False) -> str:
    return at("REF", seq, REF_BASE | (REF_TAKEOFF if takeoff else 0)
              | (REF_EMERGENCY if emergency else 0))


def pcmd_args(cmd: CmdVel) -> tuple[int, float, float, float, float]:
    """``AT*PCMD`` flag and arguments for a normalised ``CmdVel`` (forward, left, up, CCW):
    roll negative = left, pitch negative = nose down = forward, gaz up, yaw positive =
    clockwise; all zeros = flag 0 (the firmware's hover). Non-finite axes are 0."""
    c = cmd.clipped()
    vals = [0.0 if not math.isfinite(v) else float(v)
            for v in (-c.linear_y, -c.linear_x, c.linear_z, -c.angular_z)]
    vals = [v + 0.0 for v in vals]  # no -0.0 on the wire
    flag = 0 if all(v == 0.0 for v in vals) else 1
    return flag, vals[0], vals[1], vals[2], vals[3]


def at_pcmd(seq: int, cmd: CmdVel) -> str:
    return at("PCMD", seq, *pcmd_args(cmd))


def cmd_from_pcmd(flag: int, roll: float, pitch: float, gaz: float, yaw: float) -> CmdVel:
    """The emulator's side: flag 0 = hover (arguments ignored)."""
    if flag == 0:
        return CmdVel()
    return CmdVel(-pitch, -roll, gaz, -yaw).clipped()


@dataclass(frozen=True, slots=True)
class AtCommand:
    name: str
    seq: int
    args: tuple[str, ...]  # as sent (ints as text, strings without their quotes)

    def ints(self) -> tuple[int, ...]:
        try:
            return tuple(int(a) for a in self.args)
        except ValueError as exc:
            raise ArdroneProtocolError(f"AT*{self.name}: {self.args} are not integers") from exc


def parse_at(datagram: bytes) -> list[AtCommand]:
    """The commands of one datagram (``\\r`` or ``\\n`` terminated; the guide says LF, the
    SDK sends CR: both are accepted). A malformed command is an ArdroneProtocolError; a
    datagram longer than 1024 characters too."""
    if len(datagram) > AT_MAX_CHARS:
        raise ArdroneProtocolError(f"AT datagram of {len(datagram)} bytes (max 1024)")
    text = datagram.decode("ascii")
    out = []
    for raw in text.replace("\n", "\r").split("\r"):
        raw = raw.strip()
        if not raw:
            continue
        if not raw.startswith("AT*") or "=" not in raw:
            raise ArdroneProtocolError(f"not an AT command: {raw!r}")
        name, _, rest = raw[3:].partition("=")
        fields = _split_args(rest)
        try:
            seq = int(fields[0])
        except (ValueError, IndexError) as exc:
            raise ArdroneProtocolError(f"AT*{name}: no sequence number in {raw!r}") from exc
        out.append(AtCommand(name, seq, tuple(fields[1:])))
    return out


def _split_args(rest: str) -> list[str]:
    fields, cur, quoted = [], [], False
    for ch in rest:
        if ch == '"':
            quoted = not quoted
        elif ch == "," and not quoted:
            fields.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    fields.append("".join(cur))
    return fields


class AtSequencer:
    """The drone's sequence rule: a command is taken only if its number is above the last
    one taken; number 1 restarts the count (a new client)."""

    def __init__(self) -> None:
        self.last = 0
        self.dropped = 0

    def accept(self, seq: int) -> bool:
        if seq == 1 or seq > self.last:
            self.last = seq
            return True
        self.dropped += 1
        return False


# --- navdata ----------------------------------------------------------------------------------

_HEAD = struct.Struct("<IIII")
_OPT = struct.Struct("<HH")
_DEMO = struct.Struct("<IIfffifffI")  # ctrl_state battery theta phi psi altitude vx vy vz frames
DEMO_SIZE = 148  # option header + the fields above + the deprecated matrices
_PHYS = struct.Struct("<fH3f3fIII")  # accs_temp gyro_temp accs[3] (mg) gyros[3] (deg/s) ...
PHYS_SIZE = 4 + _PHYS.size  # 46
TAG_DEMO, TAG_PHYS, TAG_CHECKSUM = 0, 3, 0xFFFF


@dataclass(frozen=True, slots=True)
class NavdataPacket:
    """One navdata datagram, native units."""

    state: int
    sequence: int
    vision: int = 0
    ctrl_state: int = CTRL_LANDED << 16
    battery_pct: int = 100
    theta_mdeg: float = 0.0
    phi_mdeg: float = 0.0
    psi_mdeg: float = 0.0
    altitude_mm: int = 0
    vx_mmps: float = 0.0
    vy_mmps: float = 0.0
    vz_mmps: float = 0.0
    frames: int = 0
    accs_mg: tuple[float, float, float] | None = None  # the physical-measures option
    gyros_dps: tuple[float, float, float] | None = None
    extra_tags: tuple[int, ...] = field(default=())

    @property
    def major(self) -> int:
        return self.ctrl_state >> 16

    def bit(self, n: int) -> bool:
        return bool(self.state >> n & 1)


def pack_navdata(p: NavdataPacket) -> bytes:
    """Header, the demo option, the physical measures (if any), the checksum option."""
    body = bytearray(_HEAD.pack(NAVDATA_HEADER, p.state & 0xFFFFFFFF, p.sequence, p.vision))
    demo = _DEMO.pack(p.ctrl_state, p.battery_pct, p.theta_mdeg, p.phi_mdeg, p.psi_mdeg,
                      int(p.altitude_mm), p.vx_mmps, p.vy_mmps, p.vz_mmps, p.frames)
    body += _OPT.pack(TAG_DEMO, DEMO_SIZE) + demo + bytes(DEMO_SIZE - 4 - len(demo))
    if p.accs_mg is not None and p.gyros_dps is not None:
        body += _OPT.pack(TAG_PHYS, PHYS_SIZE) + _PHYS.pack(25.0, 0, *p.accs_mg, *p.gyros_dps,
                                                            0, 0, 0)
    body += _OPT.pack(TAG_CHECKSUM, 8) + struct.pack("<I", sum(body) & 0xFFFFFFFF)
    return bytes(body)


def parse_navdata(data: bytes) -> NavdataPacket:
    """Check the header and the checksum, read the demo and physical-measures options (others
    are skipped by their sizes). Anything inconsistent is an ArdroneProtocolError."""
    if len(data) < _HEAD.size + 8:
        raise ArdroneProtocolError(f"navdata of {len(data)} bytes is too short")
    head, state, seq, vision = _HEAD.unpack_from(data)
    if head != NAVDATA_HEADER:
        raise ArdroneProtocolError(f"navdata header 0x{head:08x} (not 0x55667788)")
    off, fields, phys, tags, checked = _HEAD.size, {}, None, [], False
    while off + 4 <= len(data):
        tag, size = _OPT.unpack_from(data, off)
        if size < 4 or off + size > len(data):
            raise ArdroneProtocolError(f"navdata option {tag} of size {size} at {off} overruns")
        if tag == TAG_CHECKSUM:
            (want,) = struct.unpack_from("<I", data, off + 4)
            if sum(data[:off]) & 0xFFFFFFFF != want:
                raise ArdroneProtocolError("navdata checksum mismatch")
            checked = True
            break
        if tag == TAG_DEMO:
            if size < 4 + _DEMO.size:
                raise ArdroneProtocolError(f"navdata demo option of size {size}")
            fields = dict(zip(("ctrl_state", "battery_pct", "theta_mdeg", "phi_mdeg",
                               "psi_mdeg", "altitude_mm", "vx_mmps", "vy_mmps", "vz_mmps",
                               "frames"), _DEMO.unpack_from(data, off + 4), strict=True))
        elif tag == TAG_PHYS and size >= 4 + _PHYS.size:
            v = _PHYS.unpack_from(data, off + 4)
            phys = (tuple(v[2:5]), tuple(v[5:8]))
        else:
            tags.append(tag)
        off += size
    if not checked:
        raise ArdroneProtocolError("navdata without its checksum option")
    return NavdataPacket(state, seq, vision, **fields,
                         accs_mg=None if phys is None else phys[0],  # type: ignore[arg-type]
                         gyros_dps=None if phys is None else phys[1],  # type: ignore[arg-type]
                         extra_tags=tuple(tags))


def flight_state(p: NavdataPacket) -> FlightState:
    if p.bit(STATE_EMERGENCY):
        return FlightState.EMERGENCY
    return _CTRL_TO_FLIGHT.get(p.major, FlightState.FLYING)


def navdata_from_packet(p: NavdataPacket, header: Header) -> Navdata:
    """The stack's FLU/SI ``Navdata``; ``altitude_m`` the ultrasound (NaN when 0: no echo)."""
    alt = p.altitude_mm * 1e-3 if p.altitude_mm > 0 else math.nan
    gyro = (0.0, 0.0, 0.0) if p.gyros_dps is None else (
        math.radians(p.gyros_dps[0]), -math.radians(p.gyros_dps[1]),
        -math.radians(p.gyros_dps[2]))
    acc = (0.0, 0.0, 0.0) if p.accs_mg is None else (
        p.accs_mg[0] * 1e-3 * G, -p.accs_mg[1] * 1e-3 * G, -p.accs_mg[2] * 1e-3 * G)
    return Navdata(header=header, roll_rad=math.radians(p.phi_mdeg * 1e-3),
                   pitch_rad=-math.radians(p.theta_mdeg * 1e-3),
                   yaw_rad=-math.radians(p.psi_mdeg * 1e-3), vx_mps=p.vx_mmps * 1e-3,
                   vy_mps=-p.vy_mmps * 1e-3, vz_mps=-p.vz_mmps * 1e-3, altitude_m=alt,
                   battery_pct=float(p.battery_pct), state=flight_state(p),
                   gyro_radps=gyro, accel_mps2=acc)


def altimeter_from_packet(p: NavdataPacket, header: Header) -> Altimeter:
    return Altimeter(header, p.altitude_mm * 1e-3 if p.altitude_mm > 0 else math.nan)


def packet_from_navdata(n: Navdata, state_bits: int, sequence: int,
                        frames: int = 0) -> NavdataPacket:
    """The emulator's side: the exact inverse of :func:`navdata_from_packet` (to float32)."""
    alt = 0 if not math.isfinite(n.altitude_m) else round(n.altitude_m * 1e3)
    gx, gy, gz = n.gyro_radps
    ax, ay, az = n.accel_mps2
    return NavdataPacket(
        state=state_bits, sequence=sequence, ctrl_state=FLIGHT_TO_CTRL[n.state] << 16,
        battery_pct=round(n.battery_pct), theta_mdeg=-math.degrees(n.pitch_rad) * 1e3,
        phi_mdeg=math.degrees(n.roll_rad) * 1e3, psi_mdeg=-math.degrees(n.yaw_rad) * 1e3,
        altitude_mm=alt, vx_mmps=n.vx_mps * 1e3, vy_mmps=-n.vy_mps * 1e3,
        vz_mmps=-n.vz_mps * 1e3, frames=frames,
        accs_mg=(ax / G * 1e3, -ay / G * 1e3, -az / G * 1e3),
        gyros_dps=(math.degrees(gx), -math.degrees(gy), -math.degrees(gz)))


# --- PaVE video ------------------------------------------------------------------------------

PAVE = struct.Struct("<4sBBHIHHHHIIBBBBIIHBBBB2sI12s")
assert PAVE.size == 64
FRAME_IDR, FRAME_P = 1, 3


@dataclass(frozen=True, slots=True)
class PaveHeader:
    payload_size: int
    frame_number: int
    timestamp_ms: int
    frame_type: int
    encoded_wh: tuple[int, int] = (640, 368)
    display_wh: tuple[int, int] = (640, 360)
    header_size: int = 64
    sps_size: int = 0
    pps_size: int = 0


def pack_pave(h: PaveHeader, payload: bytes) -> bytes:
    head = PAVE.pack(b"PaVE", 2, 4, 64, len(payload), *h.encoded_wh, *h.display_wh,
                     h.frame_number, h.timestamp_ms & 0xFFFFFFFF, 1, 0, h.frame_type, 0, 0, 0,
                     0, 1, 0, h.sps_size, h.pps_size, b"\0\0", len(payload), bytes(12))
    return head + payload


class PaveReader:
    """TCP bytes in, ``(PaveHeader, payload)`` out; a header of 68 bytes is read by its
    ``header_size``; bytes before a ``PaVE`` signature are skipped (counted)."""

    def __init__(self, max_payload: int = 2_000_000) -> None:
        self._buf = bytearray()
        self.skipped = 0
        self.max_payload = max_payload

    def feed(self, data: bytes) -> Iterator[tuple[PaveHeader, bytes]]:
        self._buf += data
        while True:
            i = self._buf.find(b"PaVE")
            if i < 0:
                keep = 3  # a signature may straddle two reads
                self.skipped += max(0, len(self._buf) - keep)
                del self._buf[:max(0, len(self._buf) - keep)]
                return
            if i:
                self.skipped += i
                del self._buf[:i]
            if len(self._buf) < PAVE.size:
                return
            f = PAVE.unpack_from(self._buf)
            header_size, payload = f[3], f[4]
            if header_size < 64 or payload > self.max_payload:
                self.skipped += 4
                del self._buf[:4]  # not a real header: look for the next signature
                continue
            if len(self._buf) < header_size + payload:
                return
            h = PaveHeader(payload, f[9], f[10], f[13], (f[5], f[6]), (f[7], f[8]),
                           header_size, f[20], f[21])
            body = bytes(self._buf[header_size:header_size + payload])
            del self._buf[:header_size + payload]
            yield h, body
