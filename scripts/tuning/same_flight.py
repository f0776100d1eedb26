"""Did two runs fly the same mission? Compares two run folders made with the inline mapper
(deterministic): every ``report.json`` field except the timings, and the decisions recorded
in each ``run.mcap`` (``monoexplore.mission.replay.recorded_decisions``). Used to show that a
refactor changed no decision (flown once on a worktree of the old commit with ``PYTHONPATH``,
once on the new one).

    python scripts/tuning/same_flight.py RUN_A RUN_B      # exit 0 same, 1 different
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from monoexplore.mission.replay import recorded_decisions

#: report fields that measure the machine, not the flight
TIMING_KEYS = ("wall_time_s", "realtime_factor", "flight_realtime_factor", "slam_track_ms_p50",
               "planner_ms_p50", "peak_rss_mb", "stage_cpu_ms_per_s", "out")


def _flat(d: object, prefix: str = "") -> dict[str, object]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, object] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else k))
    return out


def compare(a: Path, b: Path) -> dict[str, object]:
    ra = _flat(json.loads((a / "report.json").read_text()))
    rb = _flat(json.loads((b / "report.json").read_text()))
    keys = sorted(set(ra) | set(rb))
    timing = [k for k in keys if k.split(".")[0] in TIMING_KEYS]
    diff = {k: (ra.get(k), rb.get(k)) for k in keys
            if k not in timing and ra.get(k) != rb.get(k)}
    da, db = recorded_decisions(a / "run.mcap"), recorded_decisions(b / "run.mcap")
    return {"report_fields": len(keys) - len(timing), "timing_fields_ignored": len(timing),
            "report_differences": diff, "decisions": [len(da), len(db)],
            "same_decisions": da == db, "same": not diff and da == db}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_a", type=Path)
    ap.add_argument("run_b", type=Path)
    args = ap.parse_args(argv)
    res = compare(args.run_a, args.run_b)
    print(json.dumps(res, indent=2, default=str))
    return 0 if res["same"] else 1


if __name__ == "__main__":
    sys.exit(main())
