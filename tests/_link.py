"""Helpers for the hardware-backend tests against the emulators (issue 15)."""

from __future__ import annotations

import socket
import threading
import time


def free_udp_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


class TelloEmulatorThread:
    """The Tello emulator on loopback ports of its own, served by a thread until ``close``
    (or until ``stop`` is set: the drone's link goes silent)."""

    def __init__(self, room: str = "airlab", seed: int = 1, fps: float = 10, **kw) -> None:
        from monoexplore.backends.tello.protocol import TelloPorts
        from monoexplore.emulate.tello import TelloEmulator

        self.ports = TelloPorts(*free_udp_ports(3))
        self.emu = TelloEmulator(room, seed, ports=self.ports, fps=fps, **kw)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.emu.run, kwargs={"stop": self.stop},
                                       daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10)
        self.emu.close()


def spin_for(drone, seconds: float, truth=None) -> list:
    """Spin ``seconds`` of wall time, or (``truth``) until the emulated drone's own clock has
    advanced ``seconds`` (a loaded machine runs the emulator slower than the wall)."""
    out: list = []
    t_end = time.monotonic() + (seconds if truth is None else 10 * seconds)
    sim0 = None if truth is None else truth.time_s
    while time.monotonic() < t_end:
        out += drone.spin(50_000_000)
        if truth is not None and truth.time_s - sim0 >= seconds:
            break
    return out
