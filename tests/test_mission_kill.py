"""Kill tests of the mission: SIGINT in flight lands and leaves an ``aborted`` report and a
complete recording; a 2 s camera blackout in flight is survived (the thesis's recovery)."""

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
    """Airlab's start view is textured: after 2 s of black frames the emergency recovery
    relocalises in the kept map and the mission flies on to its time limit (measured: one
    loss, one recovery, coverage 0.21 at 24 s). Landing ``lost`` here would be a regression."""
    cfg = MissionConfig(faults=FaultConfig(blackout_start_s=14.0, blackout_duration_s=2.0))
    report = explore("airlab", 1, Path(tmp_path), max_flight_time_s=24.0, progress=False,
                     config=cfg)
    assert report.collisions == 0
    assert report.tracking_losses >= 1  # the blackout was noticed
    assert report.outcome.value == "time_limit" and report.stop_reason == "time_limit"
    assert report.recoveries >= 1
    steps = [rm.msg.detail for rm in read_recording(Path(tmp_path) / "run.mcap",
                                                    ["/mission/state"])]
    lost = next(i for i, s in enumerate(steps) if s["event"] == "tracking_lost")
    assert [s["to"] for s in steps[lost:lost + 3]] == [
        "ptam_tracking_lost", "ptam_tracking_recovering", "hovering"]
    assert not any(s["to"] == "reinitialising" for s in steps)  # no new map was needed


def test_sigterm_to_a_grid_lands_the_running_mission_and_keeps_the_summary(tmp_path):
    """SIGTERM to ``bench explore`` alone (not its process group, as a scheduler sends it):
    the running mission is told to land and reports ``aborted``, the missions not started
    are rows saying so, the summary is written, and the command exits 130 promptly."""
    import json

    out = tmp_path / "grid"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cmd = [sys.executable, "-m", "monoexplore.cli", "bench", "explore", "--rooms", "airlab",
           "--strategies", "dynamic", "--seeds", "3", "--max-flight-time", "120", "--jobs",
           "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        mcap = out / "airlab" / "dynamic" / "seed1" / "run.mcap"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # until the first mission is flying
            if mcap.exists() and mcap.stat().st_size > 3_000_000:
                break
            time.sleep(0.5)
        assert mcap.exists(), "the first mission never started"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err.decode()[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    rows = {r["seed"]: r for r in summary["runs"]}
    assert rows[1]["outcome"] == "aborted" and rows[1]["collisions"] == 0
    assert load_report(out / "airlab" / "dynamic" / "seed1" / "report.json").outcome.value == (
        "aborted")
    for seed in (2, 3):
        assert rows[seed]["outcome"] == "failed" and "not run" in rows[seed]["error"]
    assert scan_recording(mcap).complete


def test_killed_workers_are_restarted_and_the_report_says_so(tmp_path):
    """Issue 14: the render worker and the bundle-adjustment worker SIGKILLed in flight (at
    10 s and 12 s). Each is restarted (the camera drops the frames in flight; one
    adjustment runs in-process), the mission flies on to its time limit without a contact,
    and report.json's ``workers`` records one death and one restart of each."""
    from monoexplore.drone.faults import FaultKind, FaultSpec

    cfg = MissionConfig(faults=FaultConfig(inject=(
        FaultSpec(FaultKind.KILL_RENDER_WORKER, 10.0, 0.1),
        FaultSpec(FaultKind.KILL_BA_WORKER, 12.0, 0.1))))
    report = explore("airlab", 1, Path(tmp_path), max_flight_time_s=30.0, progress=False,
                     config=cfg)
    assert report.outcome.value == "time_limit" and report.collisions == 0
    workers = {w["worker"]: dict(w) for w in report.workers}
    assert workers["render"] == {"worker": "render", "deaths": 1, "restarts": 1,
                                 "camera_dead": False}
    assert workers["bundle_adjustment"] == {"worker": "bundle_adjustment", "deaths": 1,
                                            "restarts": 1, "in_process": False}
    faults = [rm.msg.detail for rm in read_recording(Path(tmp_path) / "run.mcap", ["/events"])
              if rm.msg.name == "fault"]
    assert [(f["fault"], f["started"]) for f in faults] == [
        ("kill_render_worker", True), ("kill_render_worker", False),
        ("kill_ba_worker", True), ("kill_ba_worker", False)]
    assert scan_recording(Path(tmp_path) / "run.mcap").complete
