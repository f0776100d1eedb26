"""The DJI/Ryze Tello SDK 2.0 wire protocol, as pure functions (no sockets): the state string,
the ``rc`` stick command, the video's datagram framing, and the conversions between the
Tello's units and frames and the stack's messages (``Navdata``, ``Altimeter``, ``CmdVel``).

Facts (ports, units, framing) are from ``../shared/HARDWARE.md`` with its sources. What the
SDK leaves open is decided once here, in :data:`TELLO_FRAMES`, and the emulator implements
the exact inverse; items marked *check* are to confirm on a real Tello:

* attitude in degrees, aircraft convention: pitch positive nose up, roll positive right side
  down, yaw positive clockwise seen from above (*check* the pitch sign);
* ``vgx``, ``vgy``, ``vgz`` in dm/s in the heading frame, x forward, y right, z down
  (*check*: one report has the z sign inverted);
* ``tof`` in cm, 10 when out of range or below ~30 cm (taken as no echo); ``h`` cm above the
  take-off point; ``bat`` percent; ``agx..agz`` in 0.001 g.

The stack's frames are FLU (x forward, y left, z up; yaw counter-clockwise), so pitch, yaw and
the y and z speeds change sign.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from monoexplore.backends.h264 import nal_type, nal_units
from monoexplore.errors import ConfigError
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Navdata

#: the largest video datagram; a shorter one ends a frame (tello_ros, Tello-Python)
VIDEO_MTU = 1460
#: the Tello answers ``tof`` with this when it has no echo (out of range, or below ~30 cm)
TOF_NO_ECHO_CM = 10.0
G = 9.80665


@dataclass(frozen=True, slots=True)
class TelloPorts:
    """UDP ports: ``command`` on the drone (replies come back to the sender's port),
    ``state`` and ``video`` on the client (the drone sends to them)."""

    command: int = 8889
    state: int = 8890
    video: int = 11111

    def __post_init__(self) -> None:
        for name in ("command", "state", "video"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 <= v <= 65535):
                raise ConfigError(f"tello port {name} must be 0..65535, got {v!r}")


@dataclass(frozen=True, slots=True)
class RcScale:
    """Stick percent per unit of the stack's normalised command, per axis. ``CmdVel``'s
    +-1 means the AR.Drone's 12 deg tilt, 0.7 m/s climb and 100 deg/s yaw; what a Tello does
    at a given stick percent depends on its ``speed`` setting (*check* on hardware with
    ``monoexplore identify``). Defaults: full stick for a full command."""

    roll: float = 100.0
    pitch: float = 100.0
    throttle: float = 100.0
    yaw: float = 100.0

    def __post_init__(self) -> None:
        for name in ("roll", "pitch", "throttle", "yaw"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v <= 100.0):
                raise ConfigError(f"tello rc scale {name} must be in (0, 100], got {v!r}")


# --- the state string ------------------------------------------------------------------------

#: keys whose values are numbers in every SDK version (the rest are kept as strings)
NUMERIC_KEYS = ("mid", "x", "y", "z", "pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ",
                "temph", "tof", "h", "bat", "baro", "time", "agx", "agy", "agz")


@dataclass(frozen=True, slots=True)
class TelloState:
    """One state datagram. Units are the Tello's (see the module docstring)."""

    pitch_deg: float
    roll_deg: float
    yaw_deg: float
    vgx: float
    vgy: float
    vgz: float
    tof_cm: float
    h_cm: float
    bat_pct: float
    baro_m: float = math.nan
    time_s: float = 0.0
    agx: float = 0.0
    agy: float = 0.0
    agz: float = -1000.0
    #: every other key, as sent (``mpry`` holds commas; newer firmware adds keys)
    extra: Mapping[str, str] = field(default_factory=dict)


class TelloProtocolError(ValueError):
    """A datagram that is not what the Tello protocol says."""


def parse_state(data: bytes | str) -> TelloState:
    """Parse ``key:value;...;\\r\\n``. Required: pitch, roll, yaw, vgx, vgy, vgz, tof, h, bat.
    A missing required key or a non-number where a number belongs is a TelloProtocolError
    (so a garbled datagram is dropped, never half-read); unknown keys are kept as strings."""
    text = data.decode("ascii", errors="strict") if isinstance(data, bytes) else data
    fields: dict[str, str] = {}
    for item in text.strip().split(";"):
        item = item.strip()
        if not item:
            continue
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise TelloProtocolError(f"tello state: {item!r} is not key:value")
        fields[key] = value
    nums: dict[str, float] = {}
    for key in NUMERIC_KEYS:
        if key in fields:
            try:
                nums[key] = float(fields[key])
            except ValueError as exc:
                raise TelloProtocolError(f"tello state: {key}={fields[key]!r} is not a number"
                                         ) from exc
    required = ("pitch", "roll", "yaw", "vgx", "vgy", "vgz", "tof", "h", "bat")
    missing = [k for k in required if k not in nums]
    if missing:
        raise TelloProtocolError(f"tello state: missing {', '.join(missing)}")
    extra = {k: v for k, v in fields.items() if k not in nums}
    return TelloState(
        pitch_deg=nums["pitch"], roll_deg=nums["roll"], yaw_deg=nums["yaw"], vgx=nums["vgx"],
        vgy=nums["vgy"], vgz=nums["vgz"], tof_cm=nums["tof"], h_cm=nums["h"],
        bat_pct=nums["bat"], baro_m=nums.get("baro", math.nan), time_s=nums.get("time", 0.0),
        agx=nums.get("agx", 0.0), agy=nums.get("agy", 0.0), agz=nums.get("agz", -1000.0),
        extra=extra)


def format_state(s: TelloState) -> bytes:
    """The state datagram a Tello sends (SDK 2.0 key order, integers where the drone sends
    integers), ending ``;\\r\\n``."""
    parts = [
        ("mid", "-1"), ("x", "0"), ("y", "0"), ("z", "0"), ("mpry", "0,0,0"),
        ("pitch", f"{round(s.pitch_deg)}"), ("roll", f"{round(s.roll_deg)}"),
        ("yaw", f"{round(s.yaw_deg)}"), ("vgx", f"{round(s.vgx)}"), ("vgy", f"{round(s.vgy)}"),
        ("vgz", f"{round(s.vgz)}"), ("templ", "46"), ("temph", "49"),
        ("tof", f"{round(s.tof_cm)}"), ("h", f"{round(s.h_cm)}"), ("bat", f"{round(s.bat_pct)}"),
        ("baro", f"{s.baro_m:.2f}" if math.isfinite(s.baro_m) else "0.00"),
        ("time", f"{round(s.time_s)}"), ("agx", f"{s.agx:.2f}"), ("agy", f"{s.agy:.2f}"),
        ("agz", f"{s.agz:.2f}"),
    ]
    return ("".join(f"{k}:{v};" for k, v in parts) + "\r\n").encode("ascii")


# --- conversions to and from the stack's messages --------------------------------------------

def navdata_from_state(s: TelloState, header: Header, state: FlightState) -> Navdata:
    """The stack's ``Navdata`` (FLU, SI) from a Tello state; ``state`` is the flight state the
    backend keeps (the Tello does not report one). ``altitude_m`` is the ToF range (NaN
    without echo); the accelerometer is the specific force in m/s^2, z up."""
    alt = altimeter_range_m(s)
    return Navdata(
        header=header,
        roll_rad=math.radians(s.roll_deg),
        pitch_rad=-math.radians(s.pitch_deg),
        yaw_rad=-math.radians(s.yaw_deg),
        vx_mps=0.1 * s.vgx,
        vy_mps=-0.1 * s.vgy,
        vz_mps=-0.1 * s.vgz,
        altitude_m=alt,
        battery_pct=float(s.bat_pct),
        state=state,
        accel_mps2=(s.agx * 1e-3 * G, -s.agy * 1e-3 * G, -s.agz * 1e-3 * G),
    )


def altimeter_range_m(s: TelloState) -> float:
    """The ToF range in metres, NaN where the Tello reports no echo (``tof`` <= 10)."""
    return math.nan if s.tof_cm <= TOF_NO_ECHO_CM else 0.01 * s.tof_cm


def altimeter_from_state(s: TelloState, header: Header) -> Altimeter:
    return Altimeter(header, altimeter_range_m(s))


def tof_cm_from_range(range_m: float) -> float:
    """The ``tof`` a Tello reports for a downward range (m): cm, or 10 with no echo."""
    return TOF_NO_ECHO_CM if not math.isfinite(range_m) or range_m < 0.3 else 100.0 * range_m


def state_from_navdata(n: Navdata, h_cm: float, time_s: float = 0.0,
                       range_m: float | None = None) -> TelloState:
    """The emulator's side: the Tello state a simulated drone's navdata stands for (the
    exact inverse of :func:`navdata_from_state`, to the Tello's integer resolution).
    ``tof`` comes from ``range_m`` (the downward range sensor) when given, else from the
    navdata's altitude."""
    tof = tof_cm_from_range(n.altitude_m if range_m is None else range_m)
    ax, ay, az = n.accel_mps2
    return TelloState(
        pitch_deg=-math.degrees(n.pitch_rad), roll_deg=math.degrees(n.roll_rad),
        yaw_deg=_wrap_deg(-math.degrees(n.yaw_rad)), vgx=10.0 * n.vx_mps, vgy=-10.0 * n.vy_mps,
        vgz=-10.0 * n.vz_mps, tof_cm=tof, h_cm=h_cm, bat_pct=n.battery_pct, time_s=time_s,
        agx=ax / G * 1e3, agy=-ay / G * 1e3, agz=-az / G * 1e3)


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def rc_from_cmd(cmd: CmdVel, scale: RcScale = RcScale()) -> tuple[int, int, int, int]:
    """``rc a b c d`` (roll right, pitch forward, up, yaw clockwise; integers -100..100) for a
    normalised ``CmdVel`` (forward, left, up, counter-clockwise). Non-finite axes are 0."""
    c = cmd.clipped()

    def stick(v: float, k: float) -> int:
        return 0 if not math.isfinite(v) else max(-100, min(100, round(v * k)))

    return (stick(-c.linear_y, scale.roll), stick(c.linear_x, scale.pitch),
            stick(c.linear_z, scale.throttle), stick(-c.angular_z, scale.yaw))


def cmd_from_rc(a: int, b: int, c: int, d: int, scale: RcScale = RcScale()) -> CmdVel:
    """The emulator's side: the normalised command that ``rc a b c d`` stands for."""
    return CmdVel(linear_x=b / scale.pitch, linear_y=-a / scale.roll,
                  linear_z=c / scale.throttle, angular_z=-d / scale.yaw).clipped()


def format_rc(sticks: tuple[int, int, int, int]) -> bytes:
    return ("rc " + " ".join(str(int(v)) for v in sticks)).encode("ascii")


def parse_rc(text: str) -> tuple[int, int, int, int]:
    """``rc a b c d`` -> the four sticks; anything else (floats included: the SDK takes
    integers) is a TelloProtocolError."""
    parts = text.split()
    if len(parts) != 5 or parts[0] != "rc":
        raise TelloProtocolError(f"not an rc command: {text!r}")
    try:
        vals = tuple(int(p) for p in parts[1:])
    except ValueError as exc:
        raise TelloProtocolError(f"rc takes four integers: {text!r}") from exc
    if any(abs(v) > 100 for v in vals):
        raise TelloProtocolError(f"rc sticks are -100..100: {text!r}")
    return vals  # type: ignore[return-value]


# --- H.264 Annex-B over datagrams ------------------------------------------------------------

def packetize(access_unit: bytes, mtu: int = VIDEO_MTU) -> list[bytes]:
    """The datagrams a Tello sends for one encoded frame: SPS and PPS (types 7, 8) as separate
    small datagrams, then the rest in ``mtu``-byte pieces; the last piece is shorter than
    ``mtu`` (an empty-tail frame gets a zero-byte filler NAL so that it still ends short)."""
    headers = [n for n in nal_units(access_unit) if nal_type(n) in (7, 8)]
    body = b"".join(n for n in nal_units(access_unit) if nal_type(n) not in (7, 8))
    if len(body) % mtu == 0:
        body += b"\x00\x00\x00\x01\x0c"  # filler data NAL: the frame must end in a short one
    return headers + [body[i:i + mtu] for i in range(0, len(body), mtu)]


def _has_slice(buf: bytes) -> bool:
    return any(nal_type(n) in (1, 5) for n in nal_units(buf))


class FrameAssembler:
    """Datagrams in, whole access units out. A datagram shorter than ``mtu`` ends a piece;
    pieces holding only parameter sets (SPS/PPS) are kept for the frame they precede. A
    datagram that starts a NAL while the buffer already holds a slice (a frame that ended
    exactly on ``mtu``) first closes that frame."""

    def __init__(self, mtu: int = VIDEO_MTU, max_bytes: int = 4_000_000) -> None:
        self.mtu, self.max_bytes = mtu, max_bytes
        self._buf = bytearray()
        self.overflows = 0

    def feed(self, datagram: bytes) -> list[bytes]:
        out: list[bytes] = []
        if self._buf and _starts_access_unit(datagram) and _has_slice(bytes(self._buf)):
            out.append(bytes(self._buf))
            self._buf.clear()
        self._buf += datagram
        if len(self._buf) > self.max_bytes:  # a lost end: drop, do not grow without bound
            self._buf.clear()
            self.overflows += 1
            return out
        if len(datagram) < self.mtu and _has_slice(bytes(self._buf)):
            out.append(bytes(self._buf))
            self._buf.clear()
        return out


def _starts_access_unit(datagram: bytes) -> bool:
    """The datagram begins with a NAL that only begins a frame: an access unit delimiter, a
    parameter set, or a slice whose first macroblock is 0 (ue(v) 0 is the single bit 1)."""
    if not datagram.startswith((b"\x00\x00\x00\x01", b"\x00\x00\x01")):
        return False
    off = 4 if datagram[2] == 0 else 3
    if len(datagram) <= off + 1:
        return False
    t = datagram[off] & 0x1F
    return t in (7, 8, 9) or (t in (1, 5) and bool(datagram[off + 1] & 0x80))
