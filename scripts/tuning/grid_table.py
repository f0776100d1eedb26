"""A markdown table of a ``bench explore`` output folder, one row per run, failed runs and
missing values shown (``—``), with the median coverage over every run:

    python scripts/tuning/grid_table.py OUT_DIR [--rooms-dir DIR]

``OUT_DIR`` is the folder given to ``bench explore --out`` (ROOM/STRATEGY/seedN/report.json;
a run without a report is listed as failed). With ``--rooms-dir``, the generated room files
there (gen-N.yaml) add the outline and plain-wall share from their header.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

COLUMNS = ("outcome", "stop_reason", "flight_time_s", "coverage", "free_precision",
           "collisions", "min_clearance_m", "tracking_losses", "unscaled_flight_s")


def fmt(v: object, key: str) -> str:
    if v is None:
        return "—"
    if key in ("flight_time_s", "unscaled_flight_s"):
        return f"{float(v):.1f} s"
    if key == "min_clearance_m":
        return f"{float(v):.2f} m"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("out", type=Path)
    args = ap.parse_args()
    rows, cov = [], []
    for run in sorted(p for p in args.out.glob("*/*/seed*") if p.is_dir()):
        rep = run / "report.json"
        name = f"{run.parts[-3]} {run.parts[-1].removeprefix('seed')}"
        if not rep.is_file():
            rows.append(f"| {name} | failed (no report) |" + " — |" * (len(COLUMNS) - 1))
            cov.append(0.0)
            continue
        r = json.loads(rep.read_text())
        cov.append(float(r.get("coverage") or 0.0))
        rows.append(f"| {name} | " + " | ".join(fmt(r.get(k), k) for k in COLUMNS) + " |")
    print("| room, seed | " + " | ".join(COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    print("\n".join(rows))
    if cov:
        print(f"\n{len(cov)} runs; median coverage {statistics.median(cov):.3f} (a run without "
              "a report counts 0)")


if __name__ == "__main__":
    main()
