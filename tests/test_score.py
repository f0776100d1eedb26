"""`monoexplore score`: a recorded run scored afterwards against a floor plan and a true
trajectory, on a scripted recording whose answers are known exactly."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from monoexplore.bus import Bus, McapRecorder, RecorderConfig
from monoexplore.clock import SimClock
from monoexplore.eval import GridEvaluator, Outcome, RunReport
from monoexplore.eval.metrics import EvaluationError
from monoexplore.eval.report import load_report, write_report
from monoexplore.messages import Event, GridCells, Header, OccupancyGrid, PoseStamped
from monoexplore.mission.score import HULL_RADIUS_M, TruthTrajectory, _contacts, score_run
from monoexplore.world import room_from_dict

S = 1_000_000_000
UNIX0 = 1_800_000_000.0  # the wall clock's zero, in unix seconds
YAW = math.pi / 2  # take-off heading: world +y
START = (1.0, 2.0)
SPEED, T_TAKEOFF, T_FLIGHT = 0.3, 1.0, 8.0


def _room():
    return room_from_dict({
        "version": 1, "name": "box6x4", "outline": [[0, 0], [6, 0], [6, 4], [0, 4]],
        "wall_texture": "poster", "start": {"position": list(START), "yaw": YAW}})  # fmt: skip


def _true_world(t: float) -> tuple[float, float, float]:
    """Straight along the take-off heading at 0.3 m/s for 6 s: to (1.0, 3.8), 0.2 m from the
    wall y = 4 (inside the hull radius: one contact), then hover there."""
    s = SPEED * min(max(t - T_TAKEOFF, 0.0), 6.0)
    return (START[0], START[1] + s, 1.0)


def _grid(stamp_ns: int, value: int) -> OccupancyGrid:
    """Map frame: x = world y - 2, y = 1 - world x: the room is x in [-2, 2], y in [-5, 1]."""
    return OccupancyGrid(Header(0, stamp_ns, "map"), 0.1, 50, 70, (-2.5, -5.5),
                         np.full(50 * 70, value, dtype=np.int8))


def _report(**over) -> RunReport:
    base = dict(room="unknown", seed=1, strategy="dynamic", outcome=Outcome.TIME_LIMIT,
                flight_time_s=T_FLIGHT, wall_time_s=10.0, realtime_factor=0.8, coverage=None,
                coverage_curve=(), free_precision=None, occupied_precision=None,
                occupied_recall=None, collisions=None, min_clearance_m=None,
                path_length_m=None, tracking_losses=2, recoveries=1, ate_rmse_m=None,
                scale_error=None, slam_track_ms_p50=12.0, planner_ms_p50=3.0, keyframes=5,
                map_points=300, scoring="none")
    return RunReport(**(base | over))


def _run(tmp: Path, metadata: dict[str, str] | None = None) -> Path:
    run = tmp / "run"
    run.mkdir()
    write_report(_report(), run / "report.json")
    clock = SimClock()
    bus = Bus(clock)
    meta = {"clock_unix_at_zero_s": f"{UNIX0:.6f}"} if metadata is None else metadata
    with McapRecorder(run / "run.mcap", bus, RecorderConfig(threaded=False), metadata=meta):
        for k in range(0, 100):  # 10 Hz for 10 s
            clock.set_ns(k * S // 10)
            t = k / 10
            h = Header(k, clock.now_ns(), "map")
            if k == 10:
                bus.publish("/events", Event(h, "drone_command", {"action": "takeoff"}))
            if k == 30:
                bus.publish("/map/occupancy", _grid(h.stamp_ns, -1))  # nothing known yet
            # the estimate: the true path in the map frame, 0.1 m ahead along x
            x = SPEED * min(max(t - T_TAKEOFF, 0.0), 6.0)
            bus.publish("/ekf/pose", PoseStamped(h, (x + 0.1, 0.0, 1.0), (0, 0, 0, 1.0)))
        h = Header(0, clock.now_ns(), "map")
        bus.publish("/map/occupancy", _grid(h.stamp_ns, 0))  # at landing: all free
        bus.publish("/map/visited", GridCells(h, 0.1, 0.1, np.array([[0.05, 0.05]])))
    return run


def _truth(tmp: Path, summary: dict | None = None) -> Path:
    p = tmp / "truth.txt"
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for k in range(0, 121):  # 20 Hz for 6 s, then 10 Hz: uneven on purpose
        t = k * 0.05
        x, y, z = _true_world(t)
        lines.append(f"{UNIX0 + t:.4f} {x:.4f} {y:.4f} {z:.4f} 0 0 "
                     f"{math.sin(YAW / 2):.6f} {math.cos(YAW / 2):.6f}")
    for k in range(61, 101):
        t = k * 0.1
        x, y, z = _true_world(t)
        lines.append(f"{UNIX0 + t:.4f} {x:.4f} {y:.4f} {z:.4f} 0 0 "
                     f"{math.sin(YAW / 2):.6f} {math.cos(YAW / 2):.6f}")
    p.write_text("\n".join(lines) + "\n")
    if summary is not None:
        p.with_suffix(".json").write_text(json.dumps(summary))
    return p


def test_a_run_is_scored_against_the_floor_plan_from_its_recording(tmp_path):
    room = _room()
    rep = score_run(_run(tmp_path), room)
    want = GridEvaluator(room, START, YAW)(_grid(0, 0))
    assert rep.scoring == "floor_plan"
    assert rep.coverage == want.coverage == 1.0  # every explorable cell mapped free
    assert rep.free_precision == want.free_precision
    # the curve: nothing at 2 s after take-off, all at the end; take-off is t = 0
    assert rep.coverage_curve[0] == (0.0, 0.0)
    assert (pytest.approx(2.0), 0.0) in [(pytest.approx(t), c) for t, c in rep.coverage_curve]
    assert rep.coverage_curve[-1] == (T_FLIGHT, 1.0)
    # no true trajectory: nothing that needs one
    assert rep.collisions is None and rep.min_clearance_m is None and rep.ate_rmse_m is None
    # what the drone knew is kept as it was
    assert (rep.outcome, rep.tracking_losses, rep.keyframes) == (Outcome.TIME_LIMIT, 2, 5)
    on_disk = load_report(tmp_path / "run" / "scored" / "report.json")
    assert on_disk == rep
    assert load_report(tmp_path / "run" / "report.json").scoring == "none"  # not written over
    assert (tmp_path / "run" / "scored" / "map.png").stat().st_size > 0


def test_a_truth_log_gives_ate_path_length_and_contacts_along_the_path(tmp_path):
    rep = score_run(_run(tmp_path), _room(), _truth(tmp_path))
    assert rep.scoring == "floor_plan+truth_log"
    assert rep.ate_rmse_m == pytest.approx(0.1, abs=1e-3)  # the estimate's 0.1 m, nothing else
    assert rep.path_length_m == pytest.approx(SPEED * 6.0, abs=1e-3)
    assert rep.min_clearance_m == pytest.approx(0.2, abs=1e-3)  # 0.2 m from the wall y = 4
    assert rep.collisions == 1  # one entry within the hull radius, however long it stays
    assert rep.coverage == 1.0


def test_the_emulators_own_contact_count_wins_over_the_path(tmp_path):
    truth = _truth(tmp_path, {"collisions": 3, "min_clearance_m": 0.05})
    rep = score_run(_run(tmp_path), _room(), truth)
    assert (rep.collisions, rep.min_clearance_m) == (3, 0.05)


def test_path_contacts_count_entries_not_samples():
    room = _room()
    ys = [2.0, 3.9, 3.9, 2.0, 3.9, 2.0]  # in, stay, out, in, out
    n, clearance = _contacts(room, np.array([[1.0, y, 1.0] for y in ys]))
    assert n == 2 and clearance == pytest.approx(0.1)
    assert HULL_RADIUS_M == 0.26  # DESIGN §6


def test_a_run_without_a_wall_clock_cannot_meet_a_truth_log(tmp_path):
    run = _run(tmp_path, metadata={})
    with pytest.raises(EvaluationError, match="clock_unix_at_zero_s"):
        score_run(run, _room(), _truth(tmp_path))


@pytest.mark.parametrize("text, match", [
    ("1 2 3\n", "8 finite numbers"),
    ("1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", "must increase"),
    ("1 0 0 nan 0 0 0 1\n2 0 0 0 0 0 0 1\n", "8 finite numbers"),
    ("1 0 0 0 0 0 0 1\n", "fewer than 2"),
    ("a b c d e f g h\n", "not numbers"),
])
def test_a_bad_truth_log_is_refused_with_its_line(tmp_path, text, match):
    p = tmp_path / "t.txt"
    p.write_text(text)
    with pytest.raises(EvaluationError, match=match):
        TruthTrajectory.load(p)


def test_the_scored_report_never_replaces_the_runs_own(tmp_path):
    run = _run(tmp_path)
    with pytest.raises(EvaluationError, match="must not be the run folder"):
        score_run(run, _room(), out_dir=run)


def test_the_curve_is_thinned_without_a_gap_the_recording_did_not_have():
    from monoexplore.mission.score import _thin

    pts = [(0.99 * k, 0.01 * k) for k in range(21)] + [(35.0, 0.5)]  # ~1 s, then 15 s
    out = _thin(pts, 5.0)
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(out)]
    assert out[0] == pts[0] and out[-1] == pts[-1]
    assert max(gaps[:-1]) <= 5.0 and gaps[-1] > 14.0  # the recording's own gap is kept
    assert len(out) <= 7
