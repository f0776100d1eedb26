"""bench explore's rows, aggregates and totals (runs faked: the real missions are exercised
elsewhere). Failed runs and missing values are shown and counted, never dropped."""

from __future__ import annotations

import json
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest

import monoexplore.bench.explore as be
from monoexplore.eval import Outcome, RunReport, write_report
from monoexplore.eval.report import Collision, Surface

COV = {("dynamic", 1): 0.9, ("dynamic", 2): 0.7, ("circle", 1): 0.5, ("circle", 2): 0.6}


def fake_report(room, strategy, seed, coverage, collisions=0, unscaled=1.5) -> RunReport:
    hit = Collision(3.0, (1.0, -0.5, 1.0), Surface("wall", edge=2), "moving", 0.2, False)
    return RunReport(
        room=room, seed=seed, strategy=strategy, outcome=Outcome.COMPLETE, flight_time_s=20.0,
        wall_time_s=10.0, realtime_factor=2.0, coverage=coverage,
        coverage_curve=((0.0, 0.0), (10.0, coverage / 2), (20.0, coverage)),
        free_precision=0.9, occupied_precision=0.9, occupied_recall=0.5, collisions=collisions,
        min_clearance_m=0.5 - 0.1 * collisions, path_length_m=5.0, tracking_losses=0,
        recoveries=0, ate_rmse_m=0.05, scale_error=0.01, slam_track_ms_p50=10.0,
        planner_ms_p50=2.0, keyframes=10, map_points=100,
        collision_events=(hit,) * collisions, stop_reason="no_frontier_left",
        unscaled_flight_s=unscaled, peak_rss_mb=500.0)  # fmt: skip


def fake_run_one(args):
    """dynamic / circle succeed (circle seed 2: a collision and no unscaled time measured);
    star raises; spiral leaves an unreadable report."""
    _room, strategy, seed, out, _max_t, _config = args
    path = Path(out) / "report.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    if strategy == "star":
        raise RuntimeError("boom | in the planner")
    if strategy == "spiral":
        path.write_text("{ half a report")
        return str(path)
    collided = strategy == "circle" and seed == 2
    rep = fake_report("airlab", strategy, seed, COV[(strategy, seed)], collisions=int(collided),
                      unscaled=None if collided else 1.5)
    write_report(rep, path)
    return str(path)


@pytest.fixture
def result(tmp_path, monkeypatch):
    monkeypatch.setattr(be, "_run_one", fake_run_one)
    return be.bench_explore(["airlab"], ["dynamic", "circle", "star", "spiral"], [1, 2],
                            tmp_path / "b.json", tmp_path, jobs=0, progress=False)


def test_every_run_has_a_row_failed_ones_included(result, tmp_path):
    rows = result["runs"]
    assert [(r["strategy"], r["seed"]) for r in rows] == [
        (s, n) for s in ("dynamic", "circle", "star", "spiral") for n in (1, 2)]
    assert set(be.ROW_KEYS) <= set(rows[0])
    star = [r for r in rows if r["strategy"] == "star"]
    assert len(star) == 2 and all(r["outcome"] == "failed" for r in star)
    assert star[0]["error"] == "RuntimeError: boom | in the planner"
    assert all(star[0][m] is None for m in be.ROW_METRICS) and star[0]["stop_reason"] is None
    spiral = next(r for r in rows if r["strategy"] == "spiral")
    assert spiral["outcome"] == "failed" and "ReportError" in spiral["error"]
    assert {(f["strategy"], f["seed"]) for f in result["failures"]} == {
        ("star", 1), ("star", 2), ("spiral", 1), ("spiral", 2)}
    ok = rows[0]
    assert (ok["outcome"], ok["coverage"], ok["collisions"], ok["stop_reason"]) == (
        "complete", 0.9, 0, "no_frontier_left")
    assert ok["unscaled_flight_s"] == 1.5 and ok["flight_time_s"] == 20.0
    assert ok["out_dir"] == str(tmp_path / "airlab" / "dynamic" / "seed1")
    saved = json.loads((tmp_path / "b.json").read_text())
    assert saved == json.loads((tmp_path / "summary.json").read_text())
    assert saved["table"] == result["table"] == (tmp_path / "summary.md").read_text()
    assert (tmp_path / "coverage_airlab.png").exists()


def test_aggregates_count_failed_and_missing_runs(result):
    groups = {g["strategy"]: g for g in result["summary"]["groups"]}
    assert set(groups) == {"dynamic", "circle", "star", "spiral"}  # failed groups are kept
    dyn = groups["dynamic"]["metrics"]["coverage"]
    assert (dyn["median"], dyn["worst"], dyn["n"], dyn["runs"]) == (0.8, 0.7, 2, 2)
    circle = groups["circle"]
    assert circle["metrics"]["unscaled_flight_s"] == {
        "median": 1.5, "worst": 1.5, "n": 1, "runs": 2, "failed": 0, "missing": 1}
    assert circle["metrics"]["collisions"]["worst"] == 1.0
    assert "median collisions 0.5 (worst 1) over 2/2 runs" in result["table"]
    star = groups["star"]
    assert star["runs"] == 2 and star["failed"] == 2 and star["outcomes"] == {"failed": 2}
    assert star["metrics"]["coverage"] == {
        "median": None, "worst": None, "n": 0, "runs": 2, "failed": 2, "missing": 2}


def test_totals_count_everything(result):
    t = result["summary"]["totals"]
    assert (t["runs"], t["failed"]) == (8, 4)
    assert (t["collisions"], t["runs_with_collision"], t["collisions_n"]) == (1, 1, 4)
    assert (t["coverage_median"], t["coverage_min"], t["coverage_n"]) == (
        pytest.approx(0.65), 0.5, 4)
    assert t["worst_min_clearance_m"] == pytest.approx(0.4)
    assert (t["max_unscaled_flight_s"], t["unscaled_flight_n"]) == (1.5, 3)
    assert t["outcomes"] == {"complete": 4, "failed": 4}


def test_the_table_shows_failed_runs_and_null_values(result):
    table = result["table"]
    lines = table.splitlines()
    star = [line for line in lines if line.startswith("| airlab | star |")]
    assert len(star) == 2 and "| failed |" in star[0] and "| — |" in star[0]
    assert "boom \\| in the planner" in star[0]  # a '|' in the error does not break the table
    circle2 = next(line for line in lines if line.startswith("| airlab | circle | 2 |"))
    assert "| 0.600 | 1 | 0.40 | — | no_frontier_left | 20.0 |" in circle2
    star_agg = next(line for line in lines if "**airlab · star**" in line)
    assert "2 runs (failed 2)" in star_agg
    assert "median coverage — (worst —) over 0/2 runs, 2 failed" in star_agg
    circle_agg = next(line for line in lines if "**airlab · circle**" in line)
    assert "median unscaled flight [s] 1.5 (worst 1.5) over 1/2 runs, 1 without a value" in (
        circle_agg)
    dyn_agg = next(line for line in lines if "**airlab · dynamic**" in line)
    assert "median coverage 0.800 (worst 0.700) over 2/2 runs;" in dyn_agg
    totals = next(line for line in lines if line.startswith("**Totals**"))
    assert ("8 runs (4 failed); collisions in all runs 1, runs with ≥1 collision 1 "
            "(over 4/8 runs)") in totals
    assert "coverage median 0.650, min 0.500 (over 4/8 runs)" in totals
    assert "worst min clearance 0.40 m" in totals and "max unscaled flight 1.5 s" in totals
    assert "outcomes: complete 4, failed 4." in totals


def test_room_specs_become_folder_names_without_being_resolved(tmp_path, monkeypatch):
    seen = []

    def run_one(args):
        seen.append(args)
        raise FileNotFoundError("not resolved here")

    monkeypatch.setattr(be, "_run_one", run_one)
    res = be.bench_explore(["gen:12", "rooms/big office.yaml", "other/big office.yml"],
                           ["dynamic"], [3], None, tmp_path, jobs=0,
                           max_flight_time_s=30.0, progress=False)  # fmt: skip
    assert [a[0] for a in seen] == ["gen:12", "rooms/big office.yaml", "other/big office.yml"]
    assert [Path(a[3]).relative_to(tmp_path).parts[0] for a in seen] == [
        "gen-12", "big-office", "big-office-2"]
    assert all(a[4] == 30.0 for a in seen) and res["max_flight_time_s"] == 30.0
    assert [r["room"] for r in res["runs"]] == ["gen:12", "rooms/big office.yaml",
                                                "other/big office.yml"]  # fmt: skip
    assert res["summary"]["totals"]["failed"] == 3
    assert be.room_label("airlab") == "airlab" and be.room_label("./x/lab.yaml") == "lab"


def test_a_killed_worker_is_named():
    text = be.describe_error(BrokenProcessPool("A process in the process pool was terminated"))
    assert text.startswith("worker process died")


def test_a_mission_failing_in_its_worker_process_gets_a_failed_row(tmp_path):
    """The real process path (spawned worker, no monkeypatch): the room does not exist."""
    res = be.bench_explore([str(tmp_path / "nowhere.yaml")], ["dynamic"], [1], None, tmp_path,
                           jobs=1, max_flight_time_s=5.0, progress=False)  # fmt: skip
    (row,) = res["runs"]
    assert row["outcome"] == "failed" and "nowhere.yaml" in row["error"]
    assert row["coverage"] is None and res["summary"]["totals"]["failed"] == 1
