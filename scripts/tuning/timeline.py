"""Print a run's mission timeline from its recording: state changes and fusion events.

    python scripts/tuning/timeline.py RUN_DIR/run.mcap [--all]

A reading aid for tuning (what the mission did and when); it reads only the recording.
"""

from __future__ import annotations

import argparse

from monoexplore.bus.reader import read_recording

_QUIET = {"altimeter_jump", "vision_lost", "vision_regained", "dead_reckoning"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mcap")
    ap.add_argument("--all", action="store_true", help="also the frequent fusion events")
    args = ap.parse_args()
    t0 = None
    for m in read_recording(args.mcap, ["/mission/state", "/events"]):
        e = m.msg
        t0 = t0 if t0 is not None else m.log_time_ns
        if not args.all and e.name in _QUIET:
            continue
        keep = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in e.detail.items()
                if k not in ("request_seq",)}
        print(f"{(m.log_time_ns - t0) * 1e-9:8.2f}  {m.topic:15s} {e.name:22s} {keep}")


if __name__ == "__main__":
    main()
