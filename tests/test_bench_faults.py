"""(issue 14) bench faults: one mission per fault with a row that says how it ended; a garbage
frame of the wrong size is dropped and said, not the end of the mission."""

from __future__ import annotations

import json

import pytest

from monoexplore.bench.faults import (
    CATALOGUE,
    ROW_KEYS,
    FaultRow,
    bench_faults,
    fault_names,
    fault_spec,
    faults_markdown,
)
from monoexplore.bus import read_recording
from monoexplore.errors import ConfigError


def test_the_catalogue_is_valid_and_names_are_checked():
    assert len(CATALOGUE) >= 19
    for name in CATALOGUE:
        assert fault_spec(name, 40.0).at_s == 40.0  # every entry passes FaultSpec's checks
    assert fault_names("all") == list(CATALOGUE)
    assert fault_names("frame_drop_10, battery_sag") == ["frame_drop_10", "battery_sag"]
    with pytest.raises(ConfigError, match="gremlins"):
        fault_names("frame_drop_10,gremlins")
    with pytest.raises(ConfigError, match="unknown"):
        fault_names(" , ")


def test_the_table_shows_missing_values_and_failed_runs():
    rows = [FaultRow("x", "airlab", 1, "time_limit", 0, 0.8, 0.3, True, True, None),
            FaultRow("x", "office", 1, "failed", None, None, None, False, False, "Boom: no")]
    table = faults_markdown(rows)
    assert "| x | 2 | failed 1, time_limit 1 | 0 (1 missing) | 0.80 m | 1/2 | 1/2 | 1 |" in table


@pytest.fixture(scope="module")
def garbage_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults")
    result = bench_faults(["airlab"], ["garbage_size"], [1], out / "f.json", out / "grid",
                          jobs=0, max_flight_time_s=16.0, at_s=12.0, progress=False)
    return out, result


def test_a_wrong_size_frame_is_dropped_and_the_mission_flies_on(garbage_run):
    out, result = garbage_run
    (row,) = result["runs"]
    assert tuple(row) == ROW_KEYS
    assert row["outcome"] == "time_limit" and row["unhandled_exception"] is None
    assert row["report_written"] and row["recording_ok"] and row["collisions"] == 0
    assert json.loads((out / "f.json").read_text())["runs"] == result["runs"]
    run = out / "grid" / "garbage_size" / "airlab" / "seed1"
    names = [m.msg.name for m in read_recording(run / "run.mcap", ["/events"])]
    assert names.count("frame_rejected") == 1
    assert names.count("fault") == 2  # its start and its end
    report = json.loads((run / "report.json").read_text())
    assert report["faults"] == [{"fault": "garbage_frame", "at_s": 12.0, "duration_s": 0.1,
                                 "strength": 2.0}]
