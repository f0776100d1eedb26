"""The per-fault table of a ``bench faults`` grid, with what the mission did about each fault.

    python scripts/tuning/fault_table.py OUT_DIR [--window S]

For every run folder ``OUT_DIR/FAULT/ROOM/seedN`` it reads ``report.json`` (outcome,
collisions, minimum clearance, workers) and, from ``run.mcap``, the mission's answer: the
events and mission states from the fault's start (its ``fault`` event) to ``--window``
seconds after its end (default 15 s). Runs without a report are shown as NOT_RUN or FAILED,
never dropped. Prints a markdown table (one row per fault) and a detail row per run.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from monoexplore.bus.reader import read_recording

_ROUTINE = {"fault", "altimeter_jump", "height_recalibrated", "planner_decision"}


def answer(mcap: Path, window_s: float) -> tuple[list[str], list[str]]:
    """(event names in order of first appearance, mission states entered) in the window."""
    start = end = None
    names: list[str] = []
    states: list[str] = []
    for m in read_recording(str(mcap), ["/mission/state", "/events"]):
        e = m.msg
        t = m.log_time_ns * 1e-9
        if e.name == "fault" and e.detail.get("started") and start is None:
            start = t
            end = t + float(e.detail.get("duration_s") or 0.0) + window_s
            continue
        if start is None or t > end:
            continue
        if m.topic == "/mission/state":
            s = str(e.detail.get("to", e.name))
            if not states or states[-1] != s:
                states.append(s)
        elif e.name not in _ROUTINE and e.name not in names:
            names.append(e.name)
    return names, states


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("--window", type=float, default=15.0)
    args = ap.parse_args()
    root = Path(args.out)
    summary = json.loads((root / "summary.json").read_text()) if (
        root / "summary.json").exists() else None
    listed = ({(r["fault"], r["room"], r["seed"]): r for r in summary["runs"]}
              if summary else {})
    per_fault: dict[str, list[dict]] = {}
    for fault_dir in sorted(p for p in root.iterdir() if p.is_dir() and p.name != "configs"):
        for room_dir in sorted(p for p in fault_dir.iterdir() if p.is_dir()):
            for run in sorted(room_dir.glob("seed*")):
                rep = run / "report.json"
                row = {"fault": fault_dir.name, "room": room_dir.name, "run": str(run)}
                if rep.exists():
                    r = json.loads(rep.read_text())
                    row.update(outcome=r["outcome"], stop=r.get("stop_reason"),
                               collisions=r["collisions"], clearance=r["min_clearance_m"],
                               coverage=r["coverage"], workers=r.get("workers"))
                    mcap = run / "run.mcap"
                    row["events"], row["states"] = answer(mcap, args.window) if (
                        mcap.exists()) else ([], [])
                else:
                    row.update(outcome="NOT_RUN", collisions=None, clearance=None,
                               coverage=None, events=[], states=[])
                per_fault.setdefault(fault_dir.name, []).append(row)
    for key, r in listed.items():  # runs the grid lists but that have no folder yet
        fault, label = key[0], str(r["room"]).replace(":", "-")
        if not any(x["room"] == label for x in per_fault.get(fault, [])):
            not_run = "not run" in str(r.get("unhandled_exception") or "")
            per_fault.setdefault(fault, []).append(
                {"fault": fault, "room": label,
                 "outcome": "NOT_RUN" if not_run else (r.get("outcome") or "NOT_RUN"),
                 "collisions": r.get("collisions"), "clearance": r.get("min_clearance_m"),
                 "coverage": r.get("coverage"), "events": [], "states": []})
    print("| fault | runs | outcomes | collisions | min clearance | what the mission did "
          "(events and states from the fault's start to 15 s after its end; runs) |")
    print("|---|---|---|---|---|---|")
    for fault, rows in sorted(per_fault.items()):
        outs = Counter(r["outcome"] for r in rows)
        cols = [r["collisions"] for r in rows if r["collisions"] is not None]
        clr = [r["clearance"] for r in rows if r["clearance"] is not None]
        ev = Counter(n for r in rows for n in r["events"])
        did = ", ".join(f"{n} ({c}/{len(rows)})" for n, c in ev.most_common(6)) or "-"
        st = Counter(x for r in rows for x in dict.fromkeys(r["states"]))
        went = ", ".join(f"{n} ({c})" for n, c in st.most_common(5))
        print(f"| {fault} | {len(rows)} | "
              f"{', '.join(f'{k} {v}' for k, v in sorted(outs.items()))} | "
              f"{sum(cols) if cols else 'n/a'} | "
              f"{f'{min(clr):.2f} m' if clr else 'n/a'} | {did}; states: {went or '-'} |")
    print()
    for fault, rows in sorted(per_fault.items()):
        for r in rows:
            print(f"{fault:24s} {r['room']:10s} {r['outcome']:12s} coll={r['collisions']} "
                  f"clr={r['clearance']} cov={r['coverage']} states={'>'.join(r['states'])} "
                  f"events={','.join(r['events'])}")


if __name__ == "__main__":
    main()
