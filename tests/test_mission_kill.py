"""Kill tests of the mission: SIGINT in flight lands and leaves an ``aborted`` report and a
complete recording; a 2 s camera blackout in flight is survived (recovery or a safe landing)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from monoexplore.bus import read_recording, scan_recording
from monoexplore.eval import load_report
from monoexplore.mission.config import FaultConfig, MissionConfig
from monoexplore.mission.runner import explore


def test_sigint_in_flight_lands_and_finalises(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cmd = [sys.executable, "-m", "monoexplore.cli", "explore", "--room", "airlab", "--seed",
           "2", "--out", str(out), "--max-flight-time", "120", "--quiet"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait until it is flying (the mcap grows)
            mcap = out / "run.mcap"
            if mcap.exists() and mcap.stat().st_size > 3_000_000:
                break
            time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err.decode()[-2000:]
    report = load_report(out / "report.json")
    assert report.outcome.value == "aborted"
    assert report.collisions == 0
    info = scan_recording(out / "run.mcap")
    assert info.complete  # summary and footer written: it reads back to the end
    steps = [rm.msg.detail for rm in read_recording(out / "run.mcap", ["/mission/state"])]
    assert [s["to"] for s in steps[-2:]] == ["landing", "landed"]
    assert steps[-2]["event"] == "user_land"
    # the last second before touchdown is in the file: navdata up to the landing
    nav_end = max(rm.log_time_ns for rm in read_recording(out / "run.mcap", ["/drone/navdata"]))
    touchdown = [rm.log_time_ns for rm in read_recording(out / "run.mcap", ["/mission/state"])][-1]
    assert nav_end >= touchdown - 100_000_000


def test_camera_blackout_of_2s_is_survived(tmp_path):
    cfg = MissionConfig(faults=FaultConfig(blackout_start_s=14.0, blackout_duration_s=2.0))
    report = explore("airlab", 1, Path(tmp_path), max_flight_time_s=24.0, progress=False,
                     config=cfg)
    assert report.collisions == 0
    assert report.tracking_losses >= 1  # the blackout was noticed
    assert report.outcome.value in ("time_limit", "lost")  # recovered, or landed safely
    if report.outcome.value == "time_limit":
        assert report.recoveries >= 1
