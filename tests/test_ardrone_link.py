"""Issue 15: the AR.Drone 2.0 backend against the AR.Drone emulator on loopback (real UDP
navdata and AT commands, PaVE H.264 over TCP), and an unmodified client we did not write
(ardrone-sdk from PyPI) against the same emulator."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from _link import spin_for
from monoexplore.backends import open_backend
from monoexplore.backends.ardrone.drone import ArdroneConfig, ArdroneLinkError
from monoexplore.backends.ardrone.protocol import ArdronePorts
from monoexplore.messages import Altimeter, CmdVel, FlightState, Image, Navdata

pytestmark = pytest.mark.slow
HERE = Path(__file__).parent


def _free_ports() -> ArdronePorts:
    u1, t, u2 = (socket.socket(socket.AF_INET, k) for k in (
        socket.SOCK_DGRAM, socket.SOCK_STREAM, socket.SOCK_DGRAM))
    for s in (u1, t, u2):
        s.bind(("127.0.0.1", 0))
    ports = ArdronePorts(u1.getsockname()[1], t.getsockname()[1], u2.getsockname()[1])
    for s in (u1, t, u2):
        s.close()
    return ports


@pytest.fixture
def emulator():
    from monoexplore.emulate.ardrone import ArdroneEmulator

    emu = ArdroneEmulator("airlab", 1, ports=_free_ports())
    stop = threading.Event()
    th = threading.Thread(target=emu.run, kwargs={"stop": stop}, daemon=True)
    th.start()
    emu.stop_event, emu.thread = stop, th
    yield emu
    stop.set()
    th.join(10)
    emu.close()


def _until(drone, states, seconds: float = 20.0):
    t_end = time.monotonic() + seconds
    navs: list = []
    while time.monotonic() < t_end:
        navs = [m for m in drone.spin(100_000_000) if isinstance(m, Navdata)] or navs
        if navs and navs[-1].state in states:
            break
    return navs


def test_the_backend_flies_the_emulated_ardrone(emulator):
    """Full navdata (CONFIG navdata_demo FALSE, acknowledged): ~200 Hz with the IMU option;
    640x360 frames through PaVE; take-off on REF to a hover at ~1 m; a PCMD forward moves the
    true drone forward and navdata says so; REF without the take-off bit lands it."""
    backend = open_backend("ardrone:127.0.0.1", None, 0,
                           ardrone_config=ArdroneConfig(ports=emulator.ports))
    drone, truth = backend.drone, emulator.truth
    try:
        assert backend.truth is None and backend.capabilities.navdata_rate_hz == 200.0
        msgs = spin_for(drone, 1.0, truth)
        navs = [m for m in msgs if isinstance(m, Navdata)]
        assert len(navs) >= 150  # full mode: every 5 ms sample of the simulated drone
        assert len([m for m in msgs if isinstance(m, Altimeter)]) == len(navs)
        assert navs[-1].state is FlightState.LANDED and navs[-1].accel_mps2[2] > 9.0
        imgs = [m for m in spin_for(drone, 1.0) if isinstance(m, Image)]
        assert imgs and imgs[-1].data.shape == (360, 640) and imgs[-1].data.std() > 5
        assert not emulator.demo and not emulator.ack  # configured and acknowledged
        drone.takeoff()
        navs = _until(drone, (FlightState.HOVERING, FlightState.FLYING))
        assert navs[-1].state in (FlightState.HOVERING, FlightState.FLYING)
        spin_for(drone, 1.0, truth)
        x0 = float(truth.position[0])
        drone.send(CmdVel(0.4, 0.0, 0.0, 0.0))
        msgs = spin_for(drone, 1.5, truth)
        assert max(m.vx_mps for m in msgs if isinstance(m, Navdata)) > 0.2
        assert float(truth.position[0]) - x0 > 0.2 and abs(truth.yaw) < 0.2
        drone.send(CmdVel())
        drone.land()
        navs = _until(drone, (FlightState.LANDED,))
        assert navs[-1].state is FlightState.LANDED and truth.collisions == 0
    finally:
        backend.close()


def test_the_watchdog_lands_a_drone_whose_commands_stop(emulator):
    """2 s without an AT command: the emulated drone lands (the AR.Drone's com watchdog),
    and the state bit 30 is set meanwhile."""
    backend = open_backend("ardrone:127.0.0.1", None, 0,
                           ardrone_config=ArdroneConfig(ports=emulator.ports))
    target = backend.drone._DroneHandle__target  # the backend object: test introspection
    try:
        target.takeoff()
        assert _until(target, (FlightState.HOVERING, FlightState.FLYING))[-1].state in (
            FlightState.HOVERING, FlightState.FLYING)
        target._stop.set()  # the threads stop: no more commands
        time.sleep(0.3)
        assert emulator._state_bits(time.monotonic() - emulator._t0) >> 30 & 1  # com watchdog
        t_end = time.monotonic() + 15
        while time.monotonic() < t_end and emulator.counters["watchdog_landings"] == 0:
            time.sleep(0.1)
        assert emulator.counters["watchdog_landings"] == 1
    finally:
        target._close_sockets()


def test_no_navdata_is_one_clear_error():
    ports = _free_ports()
    t = time.monotonic()
    with pytest.raises(ArdroneLinkError, match=f"no AR.Drone navdata from 127.0.0.1:"
                                               f"{ports.navdata}"):
        open_backend("ardrone:127.0.0.1", None, 0,
                     ardrone_config=ArdroneConfig(ports=ports, connect_timeout_s=1.0))
    assert time.monotonic() - t < 3.0


def test_ardrone_sdk_flies_the_emulator(emulator):
    """ardrone-sdk 0.4.4 (PyPI, unmodified; its ports pointed at the emulator): its navdata
    decoder reads our demo packets, its REF takes off and lands, its PCMD flies forward.

    Its video shows nothing, and not because of us: ``ardrone/video.py`` reads the PaVE
    header with the right layout but the wrong indices (``_F_HEADER_SIZE = 2`` is the
    video_codec byte, ``_F_PAYLOAD_SIZE = 3`` the header size), so its size check rejects
    every frame laid out as the SDK's ``video_encapsulation.h`` says -- a real drone's too
    (its own network code reads the same header correctly with ``'4cBBHI'``). The assertion
    pins that: if a later release fixes it, assert the picture instead."""
    pytest.importorskip("ardrone", reason="pip install ardrone-sdk==0.4.4")
    p = emulator.ports
    r = subprocess.run([sys.executable, str(HERE / "clients" / "ardrone_sdk_flight.py"),
                        str(p.navdata), str(p.video), str(p.at)], capture_output=True,
                       text=True, timeout=150, env=dict(os.environ))
    assert r.returncode == 0, r.stderr[-3000:]
    seen = json.loads(r.stdout.strip().splitlines()[-1])
    assert seen["state_fly_before"] == 0 and seen["navdata_before"]["battery"] == 100
    assert seen["image_size"] == [640, 360] and seen["image_std"] == 0.0  # its blank image
    assert seen["state_fly_airborne"] == 1 and 700 <= seen["altitude_airborne_mm"] <= 1300
    assert seen["vx_forward_mmps"] > 200  # forward in the drone's own frame, mm/s
    assert seen["ctrl_state_end"] == 2  # LANDED
    assert emulator.truth.collisions == 0
