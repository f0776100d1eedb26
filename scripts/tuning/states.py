"""Time per mission state and counts of the safety events, from recordings.

    python scripts/tuning/states.py RUN_DIR/run.mcap [RUN_DIR2/run.mcap ...]

A reading aid for tuning (where a mission's time went); it reads only the recording.
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict

from monoexplore.bus.reader import read_recording

_COUNTED = ("pose_inconsistent", "pose_relocated", "alignment_rejected", "blind_turn",
            "landing_to_floor", "task_failed", "blank_view_conflict", "slam_map_reset")


def summary(mcap: str) -> tuple[dict[str, float], Counter]:
    spent: dict[str, float] = defaultdict(float)
    counts: Counter = Counter()
    state, since = None, None
    last = None
    for m in read_recording(mcap, ["/mission/state", "/events"]):
        t = m.log_time_ns * 1e-9
        last = t
        if state is None:  # the recording starts in INITIALISING (take-off, autoInit)
            state, since = "initialising", t
        if m.topic == "/mission/state":
            if state is not None and since is not None:
                spent[state] += t - since
            state, since = m.msg.detail["to"], t
        elif m.msg.name in _COUNTED:
            counts[m.msg.name] += 1
    if state is not None and since is not None and last is not None:
        spent[state] += last - since
    return dict(spent), counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mcap", nargs="+")
    args = ap.parse_args()
    for path in args.mcap:
        spent, counts = summary(path)
        total = sum(spent.values()) or 1.0
        parts = ", ".join(f"{k} {v:.0f} s ({100 * v / total:.0f} %)"
                          for k, v in sorted(spent.items(), key=lambda kv: -kv[1]))
        ev = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        print(f"{path}: {parts}\n    events: {ev or 'none'}")


if __name__ == "__main__":
    main()
