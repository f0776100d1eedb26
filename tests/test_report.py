"""The run report (DESIGN §4): keys, validation, atomic writes, the benchmark summary, and the
map / coverage figures."""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from matplotlib.figure import Figure

import monoexplore.eval.report as report_mod
from monoexplore.eval.metrics import EvaluationError, GridMetrics
from monoexplore.eval.report import (
    ALL_KEYS,
    EXTENSION_KEYS,
    REQUIRED_KEYS,
    Collision,
    Outcome,
    ReportError,
    RunReport,
    Surface,
    load_report,
    summarize,
    summary_markdown,
    summary_to_dict,
    write_report,
    write_summary,
)
from monoexplore.messages import Header, OccupancyGrid
from monoexplore.viz.map_figure import (
    _collision_handle,
    draw_collisions,
    draw_floorplan_map,
    figure_title,
    save_coverage_plot,
    save_map_figure,
)
from monoexplore.world import room_from_dict
from monoexplore.world.floorplan import world_to_map_transform

# DESIGN.md §4, verbatim order.
DESIGN_KEYS = (
    "room", "seed", "strategy", "outcome", "flight_time_s", "wall_time_s", "realtime_factor",
    "coverage", "coverage_curve", "free_precision", "occupied_precision", "occupied_recall",
    "collisions", "min_clearance_m", "path_length_m", "tracking_losses", "recoveries",
    "ate_rmse_m", "scale_error", "slam_track_ms_p50", "planner_ms_p50", "keyframes",
    "map_points",
)  # fmt: skip
# Ours (docs/evaluation.md): always written, optional when reading.
OUR_KEYS = ("collision_events", "stop_reason", "unscaled_flight_s", "peak_rss_mb",
            "flight_realtime_factor", "stage_cpu_ms_per_s", "faults", "workers",
            "scoring", "ablation")
WALL_HIT = {"t_s": 12.5, "position": [1.25, -0.5, 1.0], "surface": {"kind": "wall", "edge": 3},
            "mission_state": "moving", "impact_speed_mps": 0.3, "crash": False}


def make_report(**kw) -> RunReport:
    base = dict(
        room="airlab", seed=3, strategy="dynamic", outcome="complete", flight_time_s=25.0,
        wall_time_s=50.0, realtime_factor=0.5, coverage=0.8,
        coverage_curve=[[0.0, 0.0], [10.0, 0.4], [20.0, 0.7], [25.0, 0.8]],
        free_precision=0.97, occupied_precision=0.9, occupied_recall=0.6, collisions=0,
        min_clearance_m=0.4, path_length_m=12.5, tracking_losses=2, recoveries=1,
        ate_rmse_m=0.12, scale_error=0.05, slam_track_ms_p50=8.0, planner_ms_p50=3.0,
        keyframes=40, map_points=2500,
    )  # fmt: skip
    base.update(kw)
    return RunReport(**base)


# --- keys and round trip ----------------------------------------------------------------------
def test_report_has_exactly_the_design_keys_plus_ours():
    assert REQUIRED_KEYS == DESIGN_KEYS
    assert EXTENSION_KEYS == OUR_KEYS
    assert (*DESIGN_KEYS, *OUR_KEYS) == ALL_KEYS


def test_a_hardware_flight_reports_null_for_what_needs_ground_truth(tmp_path):
    """DESIGN §4: null only where the quantity does not exist for that run."""
    r = make_report(coverage=None, coverage_curve=[], free_precision=None,
                    occupied_precision=None, occupied_recall=None, collisions=None,
                    min_clearance_m=None, path_length_m=None, ate_rmse_m=None,
                    scale_error=None, scoring="none")
    write_report(r, tmp_path / "report.json")
    assert load_report(tmp_path / "report.json") == r
    with pytest.raises(ReportError, match="coverage_curve"):  # a curve needs a coverage
        make_report(coverage=None, scoring="none")
    with pytest.raises(ReportError, match="scoring"):
        make_report(scoring="guessed")
    with pytest.raises(ReportError, match="coverage_curve"):  # a sim run still needs its curve
        make_report(coverage_curve=[])


def test_json_round_trip_keeps_every_key(tmp_path):
    r = make_report(ate_rmse_m=None, ablation="ground-truth perception")
    path = write_report(r, tmp_path / "run" / "report.json")
    data = json.loads(path.read_text())
    assert tuple(data) == ALL_KEYS
    assert data["ate_rmse_m"] is None and data["outcome"] == "complete"
    assert data["coverage_curve"][1] == [10.0, 0.4]
    assert data["ablation"] == "ground-truth perception"
    back = load_report(path)
    assert back == r and back.outcome is Outcome.COMPLETE


def test_collision_events_stop_reason_and_costs_round_trip(tmp_path):
    floor = {"t_s": 30.0, "position": [-2.0, 0.5, 0.06], "surface": {"kind": "floor"},
             "mission_state": "landing", "impact_speed_mps": 3.5, "crash": False}
    corner = {**WALL_HIT, "surface": {"kind": "unknown", "geom": "wall",
                                      "candidates": ["col_wall_1", "col_wall_2"]}}
    r = make_report(collisions=3, collision_events=[WALL_HIT, floor, corner],
                    stop_reason="no_frontier_left", unscaled_flight_s=4.5, peak_rss_mb=812.5)
    assert r.collision_events[0] == Collision(12.5, (1.25, -0.5, 1.0), Surface("wall", edge=3),
                                              "moving", 0.3, False)  # fmt: skip
    assert r.collision_events[2].surface.candidates == ("col_wall_1", "col_wall_2")
    path = write_report(r, tmp_path / "report.json")
    data = json.loads(path.read_text())
    assert data["collision_events"] == [WALL_HIT, floor, corner]
    assert (data["stop_reason"], data["unscaled_flight_s"], data["peak_rss_mb"]) == (
        "no_frontier_left", 4.5, 812.5)
    assert load_report(path) == r


def test_an_older_report_without_our_keys_still_loads(tmp_path):
    d = make_report().to_dict()
    for k in OUR_KEYS:
        del d[k]
    (tmp_path / "report.json").write_text(json.dumps(d))
    r = load_report(tmp_path / "report.json")
    assert r.collision_events is None and r.stop_reason is None and r.peak_rss_mb is None


@pytest.mark.parametrize(
    ("events", "field", "message"),
    [
        ([WALL_HIT, WALL_HIT], "collision_events", "2 entries but collisions = 1"),
        ([], "collision_events", "0 entries"),
        ({"t_s": 1}, "collision_events", "expected a list"),
        ([{**WALL_HIT, "surface": {"kind": "door"}}], "collision_events[0].surface.kind",
         "not one of wall, obstacle"),
        ([{**WALL_HIT, "surface": {"kind": "wall"}}], "collision_events[0].surface.edge",
         "missing"),
        ([{**WALL_HIT, "surface": {"kind": "obstacle", "index": -2}}],
         "collision_events[0].surface.index", ">= 0"),
        ([{**WALL_HIT, "surface": {"kind": "floor", "edge": 0}}],
         "collision_events[0].surface.edge", "unknown key"),
        ([{**WALL_HIT, "surface": {"kind": "unknown"}}], "collision_events[0].surface.geom",
         "missing"),
        ([{**WALL_HIT, "position": [1.0, math.inf, 1.0]}], "collision_events[0].position",
         "finite"),
        ([{**WALL_HIT, "position": [1.0, 2.0]}], "collision_events[0].position", r"\[x, y, z\]"),
        ([{**WALL_HIT, "t_s": -1.0}], "collision_events[0].t_s", ">= 0"),
        ([{**WALL_HIT, "mission_state": ""}], "collision_events[0].mission_state", "non-empty"),
        ([{**WALL_HIT, "crash": 1}], "collision_events[0].crash", "true or false"),
        ([{**WALL_HIT, "speed": 1}], "collision_events[0].speed", "unknown key"),
        ([{k: v for k, v in WALL_HIT.items() if k != "t_s"}], "collision_events[0].t_s",
         "missing"),
    ],
)  # fmt: skip
def test_bad_collision_events_name_the_entry(events, field, message):
    with pytest.raises(ReportError, match=message) as e:
        make_report(collisions=1, collision_events=events)
    assert e.value.field == field


def test_a_collision_without_mission_state_or_speed_is_allowed():
    hit = {k: v for k, v in WALL_HIT.items() if k not in ("impact_speed_mps", "crash")}
    r = make_report(collisions=1, collision_events=[{**hit, "mission_state": None}])
    assert r.collision_events[0].mission_state is None
    assert r.collision_events[0].impact_speed_mps is None and not r.collision_events[0].crash


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [("stop_reason", "", "non-empty"), ("unscaled_flight_s", -1.0, ">= 0"),
     ("peak_rss_mb", math.nan, "finite"), ("unscaled_flight_s", "3", "number")],
)  # fmt: skip
def test_bad_extension_values_name_the_key(key, value, message):
    with pytest.raises(ReportError, match=message) as e:
        make_report(**{key: value})
    assert e.value.field == key


def test_real_runs_write_a_null_ablation(tmp_path):
    data = json.loads(write_report(make_report(), tmp_path / "report.json").read_text())
    assert "ablation" in data and data["ablation"] is None


@pytest.mark.parametrize("key", ["occupied_recall", "coverage_curve", "map_points", "room"])
def test_a_missing_key_is_named(tmp_path, key):
    d = make_report().to_dict()
    del d[key]
    (tmp_path / "report.json").write_text(json.dumps(d))
    with pytest.raises(ReportError, match=f"'{key}'") as e:
        load_report(tmp_path / "report.json")
    assert e.value.field == key and "report.json" in str(e.value)


def test_unknown_keys_and_bad_files_are_clear_errors(tmp_path):
    p = tmp_path / "report.json"
    p.write_text(json.dumps({**make_report().to_dict(), "coverge": 0.5}))
    with pytest.raises(ReportError, match="coverge"):
        load_report(p)
    p.write_text("{ half a report")
    with pytest.raises(ReportError, match="not valid JSON"):
        load_report(p)
    p.write_text("[1, 2]")
    with pytest.raises(ReportError, match="JSON object"):
        load_report(p)
    with pytest.raises(ReportError, match="no such file"):
        load_report(tmp_path / "nope.json")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("coverage", 1.2, r"\[0, 1\]"),
        ("keyframes", None, "null"),  # coverage may be null (a hardware flight): not this
        ("outcome", "exploded", "complete, battery"),
        ("collisions", -1, ">= 0"),
        ("collisions", True, "integer"),
        ("keyframes", 2.5, "integer"),
        ("flight_time_s", math.nan, "finite"),
        ("strategy", "", "non-empty"),
        ("recoveries", 3, "tracking_losses"),
    ],
)
def test_bad_values_name_the_key(key, value, message):
    with pytest.raises(ReportError, match=message) as e:
        make_report(**{key: value})
    assert e.value.field == key


def test_nullable_keys_accept_null():
    r = make_report(free_precision=None, occupied_precision=None, occupied_recall=None,
                    ate_rmse_m=None, scale_error=None, slam_track_ms_p50=None,
                    planner_ms_p50=None, realtime_factor=None)  # fmt: skip
    assert r.ate_rmse_m is None


def test_coverage_curve_must_have_a_point_every_10_s():
    with pytest.raises(ReportError, match=r"15\.0 s without a point"):
        make_report(coverage_curve=[[0.0, 0.0], [10.0, 0.4], [25.0, 0.8]])
    with pytest.raises(ReportError, match="must not decrease"):
        make_report(coverage_curve=[[0.0, 0.0], [10.0, 0.4], [5.0, 0.5], [25.0, 0.8]])
    with pytest.raises(ReportError, match="after flight_time_s"):
        make_report(coverage_curve=[[0.0, 0.0], [10.0, 0.4], [20.0, 0.7], [26.0, 0.8]])
    with pytest.raises(ReportError, match=r"coverage_curve\[1\]"):
        make_report(coverage_curve=[[0.0, 0.0], [10.0, 1.4], [20.0, 0.7], [25.0, 0.8]])
    assert make_report(flight_time_s=0.0, coverage_curve=[]).coverage_curve == ()


# --- atomic writes ----------------------------------------------------------------------------
def test_a_failed_write_leaves_the_old_report_and_no_partial_file(tmp_path, monkeypatch):
    path = write_report(make_report(coverage=0.5), tmp_path / "report.json")
    before = path.read_bytes()
    real_fdopen = os.fdopen

    class HalfWriter:
        """Writes half of what it is given, then the process 'dies'."""

        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            raise KeyboardInterrupt

    monkeypatch.setattr(report_mod.os, "fdopen", lambda fd, mode: HalfWriter(real_fdopen(fd, mode)))
    with pytest.raises(KeyboardInterrupt):
        write_report(make_report(coverage=0.9), path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert load_report(path).coverage == 0.5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]


def test_a_failed_rename_leaves_no_temporary_file(tmp_path, monkeypatch):
    def boom(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(report_mod.os, "replace", boom)
    with pytest.raises(OSError, match="disk gone"):
        write_report(make_report(), tmp_path / "report.json")
    assert list(tmp_path.iterdir()) == []


# --- the summary --------------------------------------------------------------------------------
def hand_made_reports() -> list[RunReport]:
    return [
        make_report(seed=0, coverage=0.9, collisions=0, ate_rmse_m=0.1),
        make_report(seed=1, coverage=0.5, collisions=2, ate_rmse_m=None, outcome="crashed"),
        make_report(seed=2, coverage=0.7, collisions=1, ate_rmse_m=0.3),
        make_report(seed=0, strategy="circle", coverage=0.4, collisions=0, ate_rmse_m=0.2),
        make_report(seed=0, strategy="circle", coverage=0.6, collisions=0, ate_rmse_m=0.4),
        make_report(seed=0, ablation="ground-truth perception", coverage=1.0),
        make_report(seed=0, room="bare", coverage=0.95, min_clearance_m=0.3),
    ]


def test_summary_median_and_worst_per_room_and_strategy():
    groups = summarize(hand_made_reports())
    keys = [(g.room, g.strategy, g.ablation) for g in groups]
    assert keys == [("airlab", "circle", None), ("airlab", "dynamic", None),
                    ("airlab", "dynamic", "ground-truth perception"),
                    ("bare", "dynamic", None)]  # fmt: skip
    circle, dynamic, ablated, bare = groups
    assert dynamic.runs == 3 and dict(dynamic.outcomes) == {"complete": 2, "crashed": 1}
    cov = dynamic.metrics["coverage"]
    assert (cov.median, cov.worst, cov.n) == (0.7, 0.5, 3)  # worst coverage = min
    col = dynamic.metrics["collisions"]
    assert (col.median, col.worst) == (1.0, 2.0)  # worst collisions = max
    ate = dynamic.metrics["ate_rmse_m"]
    assert (ate.median, ate.worst, ate.n) == (pytest.approx(0.2), 0.3, 2)  # null left out
    assert circle.metrics["coverage"].median == pytest.approx(0.5)  # even count: mean of two
    assert circle.metrics["ate_rmse_m"].worst == 0.4
    assert ablated.runs == 1 and ablated.metrics["coverage"].worst == 1.0
    assert bare.metrics["min_clearance_m"].worst == 0.3  # worst clearance = min


def test_summary_of_all_null_is_null():
    g = summarize([make_report(ate_rmse_m=None), make_report(seed=4, ate_rmse_m=None)])[0]
    assert g.metrics["ate_rmse_m"] == report_mod.MetricSummary(None, None, 0)
    with pytest.raises(ReportError, match="not a report key"):
        summarize([make_report()], {"covrage": report_mod.Better.HIGHER})


def test_summary_markdown_and_json(tmp_path):
    groups = summarize(hand_made_reports())
    md = summary_markdown(groups)
    head = "| room | strategy | ablation | runs | outcomes | coverage |"
    assert md.splitlines()[0].startswith(head)
    row = next(line for line in md.splitlines() if "| dynamic | – |" in line and "airlab" in line)
    assert "| 3 | complete 2, crashed 1 | 0.7 (0.5) |" in row
    assert "ground-truth perception" in md
    j, m = write_summary(groups, tmp_path / "bench")
    data = json.loads(j.read_text())
    assert data == json.loads(json.dumps(summary_to_dict(groups)))
    assert data["groups"][1]["metrics"]["coverage"] == {"median": 0.7, "worst": 0.5, "n": 3}
    assert m.read_text() == md


# --- figures ---------------------------------------------------------------------------------
ROOM = room_from_dict({
    "version": 1, "name": "fig", "outline": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "wall_texture": "plain", "walls": [{"edge": 0, "texture": "poster"}],
    "obstacles": [{"type": "box", "center": [3.0, 2.0], "size": [0.8, 0.6], "height": 0.75},
                  {"type": "cylinder", "center": [2.0, 1.0], "radius": 0.2, "height": 2.7},
                  {"type": "box", "center": [1.0, 2.3], "size": [0.5, 0.5], "height": 0.1}],
    "start": {"position": [1.0, 1.0], "yaw": math.pi / 2},
})  # fmt: skip


def test_floorplan_is_drawn_in_the_map_frame():
    """Facing north from (1, 1): world corner (0, 0) is map (-1, 1), (4, 0) is map (-1, -3)."""
    fig = Figure()
    ax = fig.add_subplot()
    draw_floorplan_map(ax, ROOM, world_to_map_transform((1.0, 1.0), math.pi / 2), 0.2)
    south = ax.lines[0]
    np.testing.assert_allclose(south.get_xdata(), [-1.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(south.get_ydata(), [1.0, -3.0], atol=1e-12)
    assert south.get_linestyle() == "-" and ax.lines[1].get_linestyle() == "--"  # poster, plain
    circle = ax.patches[1]
    np.testing.assert_allclose(circle.center, (0.0, -1.0), atol=1e-12)
    assert ax.patches[0].get_fill() and not ax.patches[2].get_fill()  # the mat is below 0.2 m


def test_map_and_coverage_figures_are_written(tmp_path):
    values = np.full((40, 50), -1, np.int8)
    values[10:30, 10:25] = 0
    values[10, 10:25] = 100
    grid = OccupancyGrid(Header(0, 0, "map"), 0.1, 50, 40, (-1.5, -3.5), values.ravel())
    visited = dataclasses.replace(grid, data=(values == 0).astype(np.int8).ravel())
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -2.0]])
    m = GridMetrics(0.5, 1.0, 0.9, 0.4, 100, 50, 15, 80, 0.1)
    out = save_map_figure(ROOM, grid, path, (1.0, 1.0), math.pi / 2, tmp_path / "map.png",
                          "fig · dynamic · seed 0", visited=visited, targets=path[1:],
                          estimated_path_xy_map=path + 0.1, metrics=m,
                          ablation="ground-truth perception")  # fmt: skip
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 400
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20  # something is drawn
    out = save_map_figure(ROOM, grid, path, (1.0, 1.0), math.pi / 2, tmp_path / "map.png",
                          "with collisions", collisions_xy_map=np.array([[1.0, -2.0]]))
    assert cv2.imread(str(out)) is not None
    cov = save_coverage_plot({"a": [(0, 0), (10, 0.5)], "b": [(0, 0), (5, 0.2)]},
                             tmp_path / "cov.png")  # fmt: skip
    assert cv2.imread(str(cov)) is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cov.png", "map.png"]  # no .part
    with pytest.raises(EvaluationError, match="path_xy_map"):
        save_map_figure(ROOM, grid, np.array([[0.0, math.nan]]), (1.0, 1.0), 0.0,
                        tmp_path / "bad.png", "bad")  # fmt: skip
    # a hardware flight without a room file: the map and the estimated path alone, framed
    # on the map's known cells (no true path, no floor plan)
    out = save_map_figure(None, grid, np.zeros((0, 2)), (0.0, 0.0), 0.0,
                          tmp_path / "hw.png", "hardware", estimated_path_xy_map=path)
    img = cv2.imread(str(out))
    assert img is not None and len(np.unique(img.reshape(-1, 3), axis=0)) > 10


def test_collisions_are_numbered_red_crosses_and_in_the_legend():
    fig = Figure()
    ax = fig.add_subplot()
    draw_collisions(ax, np.array([[1.0, -2.0], [0.5, 0.25]]))
    assert [(line.get_marker(), line.get_color()) for line in ax.lines] == [("X", "red")] * 2
    np.testing.assert_allclose(ax.lines[1].get_xydata(), [[0.5, 0.25]])
    assert [t.get_text() for t in ax.texts] == ["0", "1"]  # the index in collision_events
    assert "collision" in _collision_handle(2).get_label()
    assert "collision_events" in _collision_handle(2).get_label()
    assert _collision_handle(0).get_label() == "collisions: none"


def test_title_carries_metrics_and_the_ablation():
    m = GridMetrics(0.834, 0.97, None, 0.5, 100, 50, 0, 80, 0.1)
    t = figure_title("airlab", m, "ground-truth perception")
    assert t.startswith("[ABLATION: ground-truth perception] airlab\n")
    assert "coverage 83%" in t and "occupied precision –" in t and "occupied recall 50%" in t
    assert figure_title("airlab", None, None) == "airlab"


def test_figures_do_not_use_pyplot():
    src = Path(__file__).resolve().parents[1] / "src/monoexplore/viz/map_figure.py"
    names = [a.name for n in ast.walk(ast.parse(src.read_text())) if isinstance(n, ast.Import)
             for a in n.names] + [n.module for n in ast.walk(ast.parse(src.read_text()))
                                  if isinstance(n, ast.ImportFrom)]  # fmt: skip
    assert not any("pyplot" in (n or "") for n in names)


def test_the_stage_table_round_trips_through_json(tmp_path):
    r = make_report(stage_cpu_ms_per_s={"fusion": 120.5, "slam_tracking": 400.0, "total": 520.5})
    write_report(r, tmp_path / "report.json")
    back = load_report(tmp_path / "report.json")
    assert dict(back.stage_cpu_ms_per_s) == {"fusion": 120.5, "slam_tracking": 400.0,
                                            "total": 520.5}
    with pytest.raises(ReportError, match=r"stage_cpu_ms_per_s\.fusion"):
        make_report(stage_cpu_ms_per_s={"fusion": -3.0})
