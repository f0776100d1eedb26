"""Issue 15: the Tello backend against the Tello emulator on loopback (real UDP, real H.264),
and the emulator's own protocol rules."""

from __future__ import annotations

import time

import numpy as np
import pytest

from _link import TelloEmulatorThread, free_udp_ports, spin_for
from monoexplore.backends import open_backend
from monoexplore.backends.tello.client import TelloClient, TelloLinkError
from monoexplore.backends.tello.drone import TelloConfig
from monoexplore.backends.tello.protocol import TelloPorts
from monoexplore.messages import Altimeter, CmdVel, FlightState, Image, Navdata

pytestmark = pytest.mark.slow


_Emulator = TelloEmulatorThread


@pytest.fixture
def emulator():
    e = _Emulator()
    yield e
    e.close()


def test_the_backend_flies_the_emulated_tello(emulator):
    """On the ground: state at ~10 Hz as Navdata + Altimeter, 960x720 frames, stamps before
    arrival. Take-off: HOVERING at ~1 m (the ToF). A forward command moves the true drone
    forward (+x at yaw 0) and navdata says forward; land: LANDED, with the true drone on the
    floor. Every conversion on both sides, through real sockets and a real H.264 stream."""
    backend = open_backend("tello:127.0.0.1", None, 0,
                           tello_config=TelloConfig(ports=emulator.ports))
    drone, truth = backend.drone, emulator.emu.truth
    try:
        assert backend.truth is None and backend.capabilities.name == "tello"
        msgs = spin_for(drone, 2.0)
        navs = [m for m in msgs if isinstance(m, Navdata)]
        imgs = [m for m in msgs if isinstance(m, Image)]
        assert 12 <= len(navs) <= 24  # ~10 Hz for 2 s
        assert len([m for m in msgs if isinstance(m, Altimeter)]) == len(navs)
        assert imgs and imgs[-1].data.shape == (720, 960) and imgs[-1].data.std() > 5
        assert navs[-1].state is FlightState.LANDED and navs[-1].battery_pct > 90
        now = drone.clock.now_ns()
        assert all(m.header.stamp_ns < now for m in msgs)
        # (issue 15) the emulator stamps each frame's capture and send times: the camera
        # latency is at least the simulated camera's own 100 ms, the wire's part less
        lat = np.array(backend.diagnostics.latency_ms())
        assert len(lat) >= len(imgs) and np.all(lat[:, 0] >= 100.0)
        assert np.all((lat[:, 1] > 0.0) & (lat[:, 1] < lat[:, 0]))

        drone.takeoff()
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            navs = [m for m in drone.spin(100_000_000) if isinstance(m, Navdata)]
            if navs and navs[-1].state is FlightState.HOVERING:
                break
        assert navs and navs[-1].state is FlightState.HOVERING
        assert 0.7 < navs[-1].altitude_m < 1.3
        x0 = float(truth.position[0])
        drone.send(CmdVel(0.4, 0.0, 0.0, 0.0))
        msgs = spin_for(drone, 1.5, truth)
        assert max(m.vx_mps for m in msgs if isinstance(m, Navdata)) > 0.2
        assert abs(truth.yaw) < 0.2 and float(truth.position[0]) - x0 > 0.2
        drone.send(CmdVel())
        spin_for(drone, 1.0, truth)
        drone.land()
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            navs = [m for m in drone.spin(100_000_000) if isinstance(m, Navdata)]
            if navs and navs[-1].state is FlightState.LANDED:
                break
        assert navs and navs[-1].state is FlightState.LANDED
        assert truth.flight_state is FlightState.LANDED and truth.collisions == 0
    finally:
        backend.close()


def test_link_loss_hovers_then_lands(emulator):
    """State stops (the emulator is gone): sticks centred after hover_after_s, `land` after
    land_after_s, each an event; the flight state is LANDING, not flying on."""
    cfg = TelloConfig(ports=emulator.ports, hover_after_s=0.3, land_after_s=1.0)
    backend = open_backend("tello:127.0.0.1", None, 0, tello_config=cfg)
    target = backend.drone._DroneHandle__target  # the backend object: test introspection
    try:
        target.takeoff()
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and target._state is not FlightState.HOVERING:
            target.spin(100_000_000)
        assert target._state is FlightState.HOVERING
        target.send(CmdVel(0.2, 0.0, 0.0, 0.0))
        emulator.stop.set()  # the drone's link goes silent
        emulator.thread.join(10)
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end and target._state is not FlightState.LANDING:
            target.spin(100_000_000)
        assert [e for _, e in target.events][:2] == ["link_lost", "link_lost_landing"]
        assert target._state is FlightState.LANDING and target.link_lost
    finally:
        target._stop.set()
        target.client.close()


def test_the_emulator_answers_as_a_tello(emulator):
    """Nothing before `command`; queries in the Tello's own units; floats in rc refused;
    moves the emulator does not fly are an error, unknown words say so."""
    c = TelloClient("127.0.0.1", emulator.ports)
    try:
        with pytest.raises(TelloLinkError, match="no reply"):
            c.command("battery?", 0.5)  # not in SDK mode yet: ignored
        deadline = time.monotonic() + 15
        while True:  # the emulator may still be starting
            try:
                assert c.command("command", 1.0) == "ok"
                break
            except TelloLinkError:
                assert time.monotonic() < deadline
        assert c.command("battery?") == "100"
        assert c.command("height?") == "0dm"
        assert c.command("tof?") == "100mm"  # no echo on the ground: 10 cm, in mm
        assert c.command("rc 0.5 0 0 0") == "error"
        assert c.command("forward 50").startswith("error")
        assert c.command("dance") == "unknown command: dance"
        assert c.command("speed 500") == "error" and c.command("speed 50") == "ok"
        c.command_ok("streamon")
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and c.take_frame() is None:
            time.sleep(0.05)
        assert c.counters["frames"] >= 1 and c.counters["decode_errors"] == 0
        assert c.counters["states"] >= 1
    finally:
        c.close()


def test_a_silent_drone_is_one_clear_error():
    port = free_udp_ports(3)
    cfg = TelloConfig(ports=TelloPorts(*port), connect_timeout_s=1.0)
    t = time.monotonic()
    with pytest.raises(TelloLinkError, match=f"no Tello answers at 127.0.0.1:{port[0]}"):
        open_backend("tello:127.0.0.1", None, 0, tello_config=cfg)
    assert time.monotonic() - t < 3.0


def test_auto_land_after_fifteen_silent_seconds(monkeypatch):
    """A Tello lands by itself after 15 s without a command (here 1 s, patched); the backend's
    rc stream at 20 Hz is what keeps a real one flying."""
    import monoexplore.emulate.tello as emu_mod

    monkeypatch.setattr(emu_mod, "AUTO_LAND_S", 1.0)
    e = _Emulator()
    c = TelloClient("127.0.0.1", TelloPorts(e.ports.command, e.ports.state, e.ports.video))
    try:
        deadline = time.monotonic() + 15
        while True:
            try:
                c.command_ok("command", 1.0)
                break
            except TelloLinkError:
                assert time.monotonic() < deadline
        c.command_ok("takeoff", 20.0)
        time.sleep(3.0)  # no command for > 1 s
        assert e.emu.counters["auto_landings"] == 1
        assert e.emu.truth.flight_state in (FlightState.LANDING, FlightState.LANDED)
        assert np.isfinite(e.emu.truth.position).all()
    finally:
        c.close()
        e.close()


def test_record_writes_a_hardware_dataset_without_ground_truth(emulator, tmp_path):
    """Issue 15: ``record --drone tello`` records the drone's own streams, motors off, into a
    EuRoC dataset that our reader opens: frames at the stream's rate, navdata and altimeter
    rows, the Tello's declared mount (12 deg down) as the camera's T_BS, no ground-truth row,
    and the dataset marked complete."""
    import math

    from monoexplore.backends.record import record_drone
    from monoexplore.backends.tello.drone import TelloConfig
    from monoexplore.dataset.euroc import EurocDataset

    out = tmp_path / "ds"
    res = record_drone("tello:127.0.0.1", 3.0, out,
                       tello_config=TelloConfig(ports=emulator.ports))
    ds = EurocDataset(out)
    assert res["camera_messages"] == len(ds) and len(ds) >= 20  # the fixture streams 10 fps
    assert ds.load_image(0).shape[:2] == (720, 960)
    assert 20 <= len(ds.navdata()) <= 45 and len(ds.altimeter()) == len(ds.navdata())
    optical_axis = ds.T_body_cam[:3, 2]
    assert math.degrees(math.asin(-optical_axis[2])) == pytest.approx(12.0)
    assert ds.info["ground_truth"].startswith("none") and ds.info["complete"] is True
    gt = out / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    assert len(gt.read_text().strip().splitlines()) == 1  # the header alone
    assert emulator.emu.truth.flight_state is FlightState.LANDED  # nothing flew
