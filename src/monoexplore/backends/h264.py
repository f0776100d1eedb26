"""H.264 Annex-B byte streams, as pure functions: the NAL units of a buffer and their types.

Shared by both hardware backends and their emulators (the Tello sends Annex-B over UDP
datagrams, the AR.Drone 2.0 inside PaVE frames over TCP); the decoding itself is PyAV's.
"""

from __future__ import annotations

import time
from collections.abc import Iterator


def nal_units(data: bytes) -> Iterator[bytes]:
    """The NAL units of an Annex-B byte string, each with its start code (3 or 4 bytes)."""
    starts: list[int] = []
    i = data.find(b"\x00\x00\x01")
    while i >= 0:
        starts.append(i - 1 if i > 0 and data[i - 1] == 0 else i)
        i = data.find(b"\x00\x00\x01", i + 3)
    for k, s in enumerate(starts):
        yield data[s:starts[k + 1] if k + 1 < len(starts) else len(data)]


def _header_at(nal: bytes) -> int:
    """Where the header byte of a NAL unit with its start code (3 or 4 bytes) is."""
    return 4 if nal.startswith(b"\x00\x00\x00\x01") else 3


def nal_type(nal: bytes) -> int:
    """The type (low five bits of the header byte) of a NAL unit with its start code."""
    off = _header_at(nal)
    return nal[off] & 0x1F if len(nal) > off else -1


#: (issue 15) our emulators' capture stamp: an SEI "user data unregistered" message (payload
#: type 5) with this 16-byte UUID, then ``CAPTURE:SENT`` as ASCII microseconds since the unix
#: epoch (when the frame was captured, when it went to the encoder) -- ASCII holds no zero
#: byte, so no emulation prevention is needed. A real drone sends none: the clients measure
#: camera latency only against an emulator on the same clock.
CAPTURE_SEI_UUID = b"monoexplore-cap1"
_SEI_START = b"\x00\x00\x00\x01\x06\x05"


def capture_stamp_sei(capture_unix_s: float, sent_unix_s: float) -> bytes:
    """An Annex-B SEI NAL unit carrying both times (microsecond resolution)."""
    text = f"{round(capture_unix_s * 1e6)}:{round(sent_unix_s * 1e6)}".encode("ascii")
    size = len(CAPTURE_SEI_UUID) + len(text)
    return _SEI_START + bytes([size]) + CAPTURE_SEI_UUID + text + b"\x80"


def capture_stamp(au: bytes) -> tuple[float, float] | None:
    """(capture, sent) unix seconds stamped in access unit ``au`` by an emulator, if any."""
    for nal in nal_units(au):
        if nal_type(nal) != 6:
            continue
        body = nal[_header_at(nal) + 1:]
        if len(body) < 2 or body[0] != 5:
            continue
        size = body[1]
        payload = body[2:2 + size]
        if len(payload) != size or not payload.startswith(CAPTURE_SEI_UUID):
            continue
        parts = payload[len(CAPTURE_SEI_UUID):].split(b":")
        if len(parts) == 2 and all(p.isdigit() for p in parts):
            return int(parts[0]) * 1e-6, int(parts[1]) * 1e-6
    return None


def latency_ms(stamp: tuple[float, float]) -> tuple[float, float]:
    """(capture -> now, sent -> now) in ms for a frame decoded now (unix clock)."""
    now = time.time()
    return (now - stamp[0]) * 1e3, (now - stamp[1]) * 1e3


def with_nal_before_first_slice(au: bytes, nal: bytes) -> bytes:
    """``au`` with ``nal`` inserted just before its first slice (an SEI must precede the
    picture's VCL NAL units; SPS/PPS stay first)."""
    units = list(nal_units(au))
    for k, u in enumerate(units):
        if nal_type(u) in (1, 5):
            return b"".join(units[:k]) + nal + b"".join(units[k:])
    return au + nal
