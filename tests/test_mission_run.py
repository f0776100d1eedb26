"""End to end: one short real mission (simulator + SLAM + EKF + PID + planner, no truth in the
loop), its files, its recording and its replay; a malformed room refused before take-off."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from monoexplore.bus import read_recording, scan_recording
from monoexplore.errors import RoomError
from monoexplore.eval import load_report
from monoexplore.mission.replay import replay_run
from monoexplore.mission.runner import explore
from monoexplore.mission.topics import mission_registry
from monoexplore.world import builtin_rooms

FLIGHT_S = 16.0


def airlab_path() -> Path:
    import monoexplore.world as w

    found = sorted(Path(w.__file__).parent.rglob("airlab*.yaml"))
    assert found, "built-in airlab.yaml not found"
    return found[0]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mission")
    report = explore(str(airlab_path()), 1, out, max_flight_time_s=FLIGHT_S, progress=False)
    return out, report


def test_short_mission_flies_safely_and_writes_every_file(run):
    out, report = run
    for name in ("report.json", "map.png", "coverage.png", "run.mcap", "trajectory.csv"):
        assert (out / name).stat().st_size > 0, name
    loaded = load_report(out / "report.json")  # strict: every DESIGN §4 key, valid values
    assert loaded == report
    assert report.room == "airlab"  # a room file by path works like the built-in room
    assert report.outcome.value == "time_limit"
    assert report.collisions == 0 and report.min_clearance_m >= 0.3
    assert FLIGHT_S <= report.flight_time_s <= FLIGHT_S + 10.0
    # 16 s is autoInit (~11 s) and a few seconds of exploring from a textured start view:
    # measured 0.26 of the room proven free (airlab seed 1, commit 42c7db6)
    assert 0.15 <= report.coverage <= 1.0 and report.keyframes >= 2
    assert report.ate_rmse_m is not None and report.ate_rmse_m < 0.5
    assert report.coverage_curve[-1][0] == pytest.approx(report.flight_time_s)
    # realtime_factor counts the whole call (start-up, landing and scoring included); the
    # flight loop's own factor is beside it and is higher
    assert 0 < report.realtime_factor < report.flight_realtime_factor
    assert report.wall_time_s == pytest.approx(report.flight_time_s / report.realtime_factor)


def test_trajectory_csv_holds_the_flown_and_the_estimated_path(run):
    import numpy as np

    out, report = run
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert lines[0] == "t_s,true_x,true_y,true_z,est_x,est_y,est_z,state"
    rows = [ln.split(",") for ln in lines[1:]]
    assert all(len(r) == 8 for r in rows)
    flying = [r for r in rows if r[4] and float(r[0]) >= 0.0]
    t = np.array([float(r[0]) for r in flying])
    true = np.array([[float(v) for v in r[1:4]] for r in flying])
    est = np.array([[float(v) for v in r[4:7]] for r in flying])
    assert t[-1] == pytest.approx(report.flight_time_s, abs=1.0) and np.all(np.diff(t) > 0)
    assert np.linalg.norm(true[0, :2]) < 0.3  # the map frame starts at the take-off point
    # the path length of the true track is the report's (same samples, same frame)
    assert float(np.linalg.norm(np.diff(true, axis=0), axis=1).sum()) == pytest.approx(
        report.path_length_m, rel=0.3)
    assert float(np.median(np.linalg.norm(true - est, axis=1))) < 0.5
    assert {r[7] for r in flying} >= {"initialising", "hovering"}


def test_state_machine_went_through_init_then_tasks_then_landing(run):
    out, _ = run
    steps = [rm.msg.detail for rm in read_recording(out / "run.mcap", ["/mission/state"])]
    assert steps[0]["event"] == "init_done" and steps[0]["to"] == "hovering"
    assert any(s["event"] == "task_received" for s in steps)
    assert [s["to"] for s in steps[-2:]] == ["landing", "landed"]
    assert steps[-2]["event"] == "time_limit"


def test_recording_has_every_logged_topic_and_is_complete(run):
    out, _ = run
    info = scan_recording(out / "run.mcap")
    assert info.complete
    logged = {s.name for s in mission_registry().logged()} - {"/planner/path"}  # frontier only
    missing = {t for t in logged if info.topics.get(t, ("", 0))[1] == 0}
    assert not missing, f"never published: {missing}"
    assert info.metadata["monoexplore"]["strategy"] == "dynamic"


def test_rosbags_reads_the_recording(run):
    rosbags = pytest.importorskip("rosbags.highlevel")
    out, _ = run
    with rosbags.AnyReader([out / "run.mcap"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/planner/strategy"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert msgs and {m.drone_state for m in msgs} <= {0, 1, 2, 3}
    assert 3 in {m.drone_state for m in msgs}  # SENDING_ACTION answers are there


def test_replay_makes_the_same_decisions(run):
    out, _ = run
    result = replay_run(out / "run.mcap")
    assert result["decisions_recorded"] >= 1
    assert result["same_decisions"], json.dumps(result["mismatches"], indent=1)


def test_malformed_room_is_refused_before_take_off(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(airlab_path().read_text().replace("ceiling: 2.7", "ceiling: -1"))
    with pytest.raises(RoomError, match="ceiling"):
        explore(bad, 1, tmp_path / "out", max_flight_time_s=5, progress=False)
    assert not (tmp_path / "out" / "run.mcap").exists()


def test_builtin_rooms_include_the_acceptance_rooms():
    assert {"airlab", "office", "bare"} <= set(builtin_rooms())


def test_the_run_folder_and_the_recording_carry_the_effective_config(run):
    import yaml

    from monoexplore.mission.config import CameraMount, MissionConfig, load_mission_config
    from monoexplore.mission.runner import configure

    out, _ = run
    used = configure(MissionConfig(), "dynamic", FLIGHT_S)
    # the camera mount as flown: the backend's (the simulator's own) made explicit
    flown = dataclasses.replace(used, camera_mount=CameraMount("config", (0.12, 0.0, 0.0), 0.0))
    assert load_mission_config(out / "config.yaml") == flown  # a re-run flies the same tree
    meta = scan_recording(out / "run.mcap").metadata["monoexplore"]
    assert yaml.safe_load(meta["config_yaml"]) == yaml.safe_load((out / "config.yaml").read_text())
