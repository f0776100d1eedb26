"""New-user defects found by reading and running the CLI (issue 12's list): each a clean
one-line error with exit status 2, never a traceback or a silent success."""

from __future__ import annotations

import pytest

from monoexplore.cli import main


def test_replay_of_a_file_that_is_not_a_recording_fails(tmp_path, capsys) -> None:
    for text, why in (("not an MCAP file\n", "is not an MCAP file"),
                      ("hello\n", "holds no recorded messages")):
        junk = tmp_path / "notes.mcap"
        junk.write_text(text)
        assert main(["replay", str(junk)]) == 2
        err = capsys.readouterr().err
        assert why in err and str(junk) in err and "Traceback" not in err


@pytest.mark.parametrize("seconds", ["-5", "0", "nan", "inf", "abc"])
def test_record_refuses_a_duration_that_is_not_positive(tmp_path, capsys, seconds) -> None:
    out = tmp_path / "ds"
    with pytest.raises(SystemExit) as exc:
        main(["record", "--room", "airlab", "--trajectory", "survey", "--seconds", seconds,
              "--out", str(out)])
    assert exc.value.code == 2
    assert "--seconds" in capsys.readouterr().err
    assert not out.exists()  # nothing written half-way


def test_bench_slam_never_records_into_a_folder_that_is_not_a_dataset(tmp_path, capsys) -> None:
    mine = tmp_path / "my_files"
    mine.mkdir()
    (mine / "thesis.pdf").write_text("precious")
    code = main(["bench", "slam", "--room", "airlab", "--trajectory", "survey",
                 "--dataset", str(mine), "--json", str(tmp_path / "slam.json")])
    assert code == 2
    assert "is not a EuRoC dataset" in capsys.readouterr().err
    assert sorted(p.name for p in mine.iterdir()) == ["thesis.pdf"]  # nothing written there


def test_bench_slam_names_the_dataset_folder_after_a_room_given_by_path(tmp_path) -> None:
    from monoexplore.bench.slam import _dataset
    from monoexplore.errors import DatasetError

    room = tmp_path / "rooms" / "lab.yaml"
    room.parent.mkdir()
    room.write_text("version: 1\nname: lab2\noutline: [[0, 0], [5, 0], [5, 4], [0, 4]]\n"
                    "start: {position: [2.5, 2.0], yaw: 0.0}\n")
    folder = tmp_path / "dataset_lab2_survey"
    folder.mkdir()
    (folder / "stray.txt").write_text("x")  # not a dataset: refused before any recording
    with pytest.raises(DatasetError, match="dataset_lab2_survey"):
        _dataset(str(room), "survey", None, tmp_path / "slam.json")


def test_a_mission_exits_without_a_shutdown_traceback(tmp_path) -> None:
    """Every command that rendered (with the render worker) ended with "Exception ignored in
    MujocoRenderer.__del__ ... no attribute 'suppress'" at interpreter exit."""
    import os
    import subprocess
    import sys

    out = tmp_path / "run"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run([sys.executable, "-m", "monoexplore.cli", "explore", "--room",
                           "airlab", "--max-flight-time", "2", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "report.json").stat().st_size > 0
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr


def test_bench_control_flies_the_gains_of_its_config_file(tmp_path, monkeypatch, capsys) -> None:
    """Issue 12: ``bench control --config FILE`` honours a changed gain (and autoInit and
    SLAM parameters): the benchmark's controller is built from the file."""
    import monoexplore.bench.control as bc

    seen = {}

    def stop_before_take_off(mission, *a, **k):
        seen["pid"] = mission.control.pid.gains
        seen["autoinit"] = mission.comm.executive.autoinit.cfg
        seen["slam"], seen["strategy"] = mission.slam.config, mission.config.explore.strategy
        return {}  # no flight needed: the wiring is what is tested

    monkeypatch.setattr(bc, "_fly_script", stop_before_take_off)
    f = tmp_path / "gains.yaml"
    f.write_text("control:\n  pid:\n    kp_rp: 0.77\n  autoinit:\n    retry_turn_rad: 0.0\n"
                 "slam:\n  fast_threshold: 11\n")
    assert main(["bench", "control", "--config", str(f), "--json", str(tmp_path / "c.json")]) == 0
    assert seen["pid"].kp_rp == 0.77 and seen["autoinit"].retry_turn_rad == 0.0
    assert seen["slam"].fast_threshold == 11
    assert seen["strategy"].value == "square"  # the mission's loop flies the script's path
    assert main(["bench", "control"]) == 0  # and without a file, the mission defaults
    assert seen["pid"].kp_rp != 0.77


def test_bench_control_refuses_a_bad_config_file(tmp_path, capsys) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("control:\n  pid:\n    kp_nope: 1.0\n")
    assert main(["bench", "control", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert "control.pid.kp_nope" in err and "Traceback" not in err


def test_explore_flies_the_gains_of_its_config_file(tmp_path, monkeypatch, capsys) -> None:
    """Issue 12: ``explore --config FILE`` honours a changed gain: the PID that would fly the
    mission is built from the file (and without one, from the defaults). The mission is
    stopped right after it is built; the backend (its render worker) is freed."""
    import monoexplore.mission.runner as runner
    from monoexplore.errors import MonoexploreError

    seen = []
    original = runner.Mission.__init__

    def built_then_stop(self, *a, **kw):
        original(self, *a, **kw)
        seen.append(self.control.pid.gains.kp_rp)
        raise MonoexploreError("stopped by the test after the mission was built")

    monkeypatch.setattr(runner.Mission, "__init__", built_then_stop)
    f = tmp_path / "gains.yaml"
    f.write_text("control:\n  pid:\n    kp_rp: 0.77\n")
    assert main(["explore", "--config", str(f), "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert main(["explore", "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert seen == [0.77, 0.5]  # the file's gain, then the thesis's default
    assert "stopped by the test" in capsys.readouterr().err


def test_explore_flags_override_the_config_file_only_when_given(tmp_path, monkeypatch) -> None:
    """Issue 12: ``explore --config RUN/config.yaml`` re-runs that run: its strategy and its
    faults fly unless ``--strategy`` / ``--blackout-at`` are given (then the blackout is
    added to the file's faults, not put in their place)."""
    import monoexplore.mission.runner as runner

    seen = []

    def capture(room, seed, out, strategy="dynamic", config=None, **kw):
        seen.append((strategy, config.faults))
        raise KeyboardInterrupt  # nothing flies

    monkeypatch.setattr(runner, "explore", capture)
    f = tmp_path / "run.yaml"
    f.write_text("explore:\n  strategy: nearest_frontier\nfaults:\n  slam_reset_s: 25.0\n")
    main(["explore", "--config", str(f), "--out", str(tmp_path / "a")])
    main(["explore", "--config", str(f), "--strategy", "dynamic", "--blackout-at", "30",
          "--out", str(tmp_path / "b")])
    (s1, f1), (s2, f2) = seen
    assert s1 == "nearest_frontier" and f1.slam_reset_s == 25.0 and f1.blackout_start_s is None
    assert s2 == "dynamic" and f2.slam_reset_s == 25.0 and f2.blackout_start_s == 30.0


def test_bench_planner_plans_with_the_explore_part_of_its_config_file(tmp_path, monkeypatch,
                                                                      capsys) -> None:
    """Issue 12: ``bench planner --config FILE`` benchmarks the file's planner parameters
    (the grid's size and origin stay the benchmark's own)."""
    import monoexplore.bench.planner as bp

    seen = []
    real = bp.Planner

    def capture(cfg):
        seen.append(cfg)
        return real(cfg)

    monkeypatch.setattr(bp, "Planner", capture)
    monkeypatch.setattr(bp, "bench_planner", lambda json_path, explore=None, **kw: (
        bp.bench_one_size(50, 200, 1, explore=explore) and {}))
    f = tmp_path / "p.yaml"
    f.write_text("explore:\n  cloud_filter:\n    min_neighbours: 5\n  grid:\n"
                 "    occupied_threshold: 0.5\n")
    assert main(["bench", "planner", "--config", str(f)]) == 0
    cfg = seen[-1]
    assert cfg.cloud_filter.min_neighbours == 5 and cfg.grid.occupied_threshold == 0.5
    assert cfg.grid.width_cells == 50  # the benchmark's grid
    f.write_text("explore:\n  grid:\n    nope: 1\n")
    assert main(["bench", "planner", "--config", str(f)]) == 2
    assert "explore.grid.nope" in capsys.readouterr().err


def test_bench_controls_blindfold_withholds_only_images_while_covered() -> None:
    """bench control covers the lens at the Drone interface: while covered no Image reaches
    the mission, every other message does; uncovered, everything passes again."""
    from monoexplore.bench.control import Blindfold
    from monoexplore.messages import Header, Image, Navdata

    class _Drone:
        name = "fake"

        def spin(self, duration_ns):
            h = Header(0, duration_ns, "x")
            yield Navdata(h, 0, 0, 0, 0, 0, 0, 1.0, 90.0, 0)
            yield Image(h, b"")

    d = Blindfold(_Drone())
    assert [type(m).__name__ for m in d.spin(1)] == ["Navdata", "Image"]
    d.covered = True
    assert [type(m).__name__ for m in d.spin(2)] == ["Navdata"]
    d.covered = False
    assert [type(m).__name__ for m in d.spin(3)] == ["Navdata", "Image"]
    assert d.name == "fake"  # the rest of the drone passes through
