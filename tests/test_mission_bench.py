"""bench explore's aggregation (runs faked: the real missions are exercised elsewhere)."""

from __future__ import annotations

import json

import monoexplore.bench.explore as be
from monoexplore.eval import Outcome, RunReport, write_report


def fake_report(room, strategy, seed, coverage) -> RunReport:
    return RunReport(
        room=room, seed=seed, strategy=strategy, outcome=Outcome.COMPLETE, flight_time_s=20.0,
        wall_time_s=10.0, realtime_factor=2.0, coverage=coverage,
        coverage_curve=((0.0, 0.0), (10.0, coverage / 2), (20.0, coverage)),
        free_precision=0.9, occupied_precision=0.9, occupied_recall=0.5, collisions=0,
        min_clearance_m=0.5, path_length_m=5.0, tracking_losses=0, recoveries=0,
        ate_rmse_m=0.05, scale_error=0.01, slam_track_ms_p50=10.0, planner_ms_p50=2.0,
        keyframes=10, map_points=100)


def test_bench_explore_summarises_median_and_worst(tmp_path, monkeypatch):
    cov = {("dynamic", 1): 0.9, ("dynamic", 2): 0.7, ("circle", 1): 0.5, ("circle", 2): 0.6}

    def run_one(args):
        room, strategy, seed, out, _ = args
        if strategy == "star":
            raise RuntimeError("boom")
        path = be.Path(out) / "report.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_report(fake_report(room, strategy, seed, cov[(strategy, seed)]), path)
        return str(path)

    monkeypatch.setattr(be, "_run_one", run_one)
    result = be.bench_explore(["airlab"], ["dynamic", "circle", "star"], [1, 2],
                              tmp_path / "b.json", tmp_path, jobs=0)
    rows = {g["strategy"]: g for g in result["summary"]["groups"]}
    assert len(result["runs"]) == 4
    assert [f["strategy"] for f in result["failures"]] == ["star", "star"]
    assert (tmp_path / "summary.md").exists() and (tmp_path / "coverage_airlab.png").exists()
    saved = json.loads((tmp_path / "b.json").read_text())
    assert saved["table"] == result["table"] and "dynamic" in result["table"]
    assert rows["dynamic"]["metrics"]["coverage"]["median"] == 0.8
    assert rows["dynamic"]["metrics"]["coverage"]["worst"] == 0.7
    assert rows["circle"]["metrics"]["coverage"]["median"] == 0.55
    assert rows["circle"]["runs"] == 2 and "star" not in rows
