"""Issue 15: an unmodified client we did not write (djitellopy 2.5.0 from PyPI) against our
Tello emulator. djitellopy binds 8889/8890 on all addresses, so the emulator runs as the real
drone's 192.168.10.1 in a network namespace joined to this one by a veth pair (created and
removed here; the test is skipped with the reason where that is not possible)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
HERE = Path(__file__).parent
NS = f"metello{os.getpid()}"
VETH = f"vmt{os.getpid() % 100000}"


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


@pytest.fixture
def tello_netns():
    pytest.importorskip("djitellopy", reason="pip install --no-deps djitellopy==2.5.0")
    if shutil.which("ip") is None or os.geteuid() != 0:
        pytest.skip("needs root and iproute2 to make a network namespace for 192.168.10.1")
    if _run("ip", "netns", "add", NS).returncode != 0:
        pytest.skip("cannot create a network namespace here")
    try:
        for cmd in (("ip", "link", "add", VETH + "a", "type", "veth", "peer", "name", VETH + "b"),
                    ("ip", "link", "set", VETH + "b", "netns", NS),
                    ("ip", "addr", "add", "192.168.10.2/24", "dev", VETH + "a"),
                    ("ip", "link", "set", VETH + "a", "up"),
                    ("ip", "netns", "exec", NS, "ip", "addr", "add", "192.168.10.1/24", "dev",
                     VETH + "b"),
                    ("ip", "netns", "exec", NS, "ip", "link", "set", VETH + "b", "up"),
                    ("ip", "netns", "exec", NS, "ip", "link", "set", "lo", "up")):
            r = _run(*cmd)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the veth pair: {' '.join(cmd)}: {r.stderr.strip()}")
        yield NS
    finally:
        _run("ip", "link", "del", VETH + "a")
        _run("ip", "netns", "del", NS)


def test_djitellopy_flies_the_emulator(tello_netns, tmp_path):
    """connect (command + the state stream), state getters in the Tello's units, its own PyAV
    reader decoding our 960x720 H.264 (RGB), takeoff to ~1 m, send_rc_control forward, land."""
    env = dict(os.environ, MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl")
    emu = subprocess.Popen(
        ["ip", "netns", "exec", tello_netns, sys.executable, "-m", "monoexplore.cli", "emulate",
         "tello", "--host", "192.168.10.1", "--fps", "15", "--seconds", "150",
         "--truth", str(tmp_path / "truth.tum")],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = emu.stdout.readline()  # printed once listening
        assert line.startswith("tello emulator on 192.168.10.1:8889"), line + emu.stderr.read()
        r = subprocess.run([sys.executable, str(HERE / "clients" / "djitellopy_flight.py")],
                           capture_output=True, text=True, timeout=150, env=env)
        assert r.returncode == 0, r.stderr[-3000:]
        seen = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        emu.terminate()
        try:
            emu.wait(20)
        except subprocess.TimeoutExpired:
            emu.kill()
    assert seen["battery"] == 100 and seen["height_cm"] == 0
    assert {"pitch", "roll", "yaw", "vgx", "tof", "bat", "baro", "agz"} <= set(seen["state_keys"])
    assert seen["frame_shape"] == [720, 960, 3] and seen["frame_std"] > 5
    assert 70 <= seen["height_after_takeoff_cm"] <= 130
    assert seen["speed_x_dm_s"] >= 2  # forward stick: forward speed, in dm/s
    assert seen["height_after_land_cm"] <= 10
    truth = (tmp_path / "truth.json")
    for _ in range(50):
        if truth.exists():
            break
        time.sleep(0.1)
    assert json.loads(truth.read_text())["collisions"] == 0
