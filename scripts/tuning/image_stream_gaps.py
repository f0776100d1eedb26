"""Control ticks at which the camera stream was not live while airborne.

    python scripts/tuning/image_stream_gaps.py RUN.mcap [RUN.mcap ...]

Since 24e21fa the mission resets its count of GOOD frames in a row at every tick at which
``/drone/image`` is not live (the bus's liveness check: no frame for ``image_stale_s`` or off
its rate) once airborne; before it, a stream that stopped was lost and "regained" at every
tick. This replays the recorded image stamps through the same liveness check, at each
recorded control tick (``/cmd_vel``) after the drone first hovered or flew, and counts the
ticks where the check fails: 0 means that fix changes nothing in that run. Reads only the
recording.
"""

from __future__ import annotations

import argparse

from monoexplore.bus import Bus
from monoexplore.bus.liveness import Liveness
from monoexplore.bus.reader import read_recording
from monoexplore.clock import SimClock
from monoexplore.messages import FlightState
from monoexplore.mission.topics import mission_registry

_AIRBORNE = (FlightState.HOVERING, FlightState.FLYING)


def not_live_ticks(path: str) -> tuple[int, int, list[float]]:
    """(ticks checked, ticks not live, the first few of their times in s)."""
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    live = Liveness(bus, ["/drone/image"])
    airborne, ticks, bad, times = False, 0, 0, []
    for m in read_recording(path, ["/drone/image", "/drone/navdata", "/cmd_vel"]):
        t = m.log_time_ns
        if t > clock.now_ns():
            clock.set_ns(t)
        if m.topic == "/drone/image":
            bus.publish("/drone/image", m.msg)
        elif m.topic == "/drone/navdata":
            airborne = airborne or m.msg.state in _AIRBORNE
        elif airborne:
            ticks += 1
            if not live.check(t).ok:
                bad += 1
                if len(times) < 5:
                    times.append(round(t * 1e-9, 2))
    return ticks, bad, times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mcap", nargs="+")
    args = ap.parse_args()
    total = 0
    for path in args.mcap:
        ticks, bad, times = not_live_ticks(path)
        total += bad
        print(f"{path}: {bad} of {ticks} airborne ticks without a live camera stream {times}")
    print(f"total: {total} ticks in {len(args.mcap)} recordings")


if __name__ == "__main__":
    main()
