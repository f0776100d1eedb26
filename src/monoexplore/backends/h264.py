"""H.264 Annex-B byte streams, as pure functions: the NAL units of a buffer and their types.

Shared by both hardware backends and their emulators (the Tello sends Annex-B over UDP
datagrams, the AR.Drone 2.0 inside PaVE frames over TCP); the decoding itself is PyAV's.
"""

from __future__ import annotations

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


def nal_type(nal: bytes) -> int:
    """The type (low five bits of the header byte) of a NAL unit with its start code."""
    off = 4 if nal.startswith(b"\x00\x00\x00\x01") else 3
    return nal[off] & 0x1F if len(nal) > off else -1
