"""(issue 11) A landing that starts over a raised surface (a desk, a counter) first flies back
over the floor -- on a trusted pose, to a near place, within a bounded time -- then lands."""

from __future__ import annotations

import numpy as np

from monoexplore.fusion.types import EstimatorMode, FilterState, TrackingQuality
from monoexplore.messages import Event
from monoexplore.mission.state_machine import MissionState
from test_scale_recovery import _comm, _run

MS = 1_000_000


class _RaisedFusion:
    """A filter at ``xy`` over a surface ``elevation`` m above the take-off floor."""

    def __init__(self) -> None:
        self.xy, self.elevation, self.std = (0.5, -0.3), 0.0, 0.02

    def predicted(self, now_ns: int) -> FilterState:
        x = np.zeros(10)
        x[:3] = (*self.xy, 1.2)
        return FilterState(now_ns, x, np.eye(10), EstimatorMode.VISUAL, TrackingQuality.GOOD,
                           None if self.std is None else 1.0, 1.0, self.std,
                           self.elevation, 1.2 - self.elevation)

    current = predicted


def _setup(**mission: object):
    clock, bus, comm, _f, _states = _comm(**mission)
    fusion = _RaisedFusion()
    comm.fusion = comm.control.fusion = fusion
    seen: list[Event] = []
    bus.subscribe("/events", seen.append)
    t = _run(clock, bus, comm, 1.0)  # hovering over the floor: remembered
    fusion.xy, fusion.elevation = (1.5, -0.3), 0.9  # now over a 0.9 m counter
    t = _run(clock, bus, comm, 0.5, t)
    return clock, bus, comm, fusion, seen, t


def _lands(seen: list[Event]) -> int:
    return sum(1 for e in seen if e.name == "drone_command" and e.detail["action"] == "land")


def test_over_a_counter_the_drone_flies_back_over_the_floor_then_lands():
    clock, bus, comm, fusion, seen, t = _setup()
    comm.executive.user_land = True
    t = _run(clock, bus, comm, 0.5, t)
    assert comm.sm.state is MissionState.LANDING
    moves = [e for e in seen if e.name == "landing_to_floor"]
    assert len(moves) == 1 and (moves[0].detail["x"], moves[0].detail["y"]) == (0.5, -0.3)
    assert moves[0].detail["surface_m"] == 0.9
    assert _lands(seen) == 0  # not yet: it flies first
    target = comm.control.pid.target
    assert target is not None and (target.x, target.y) == (0.5, -0.3)
    fusion.xy, fusion.elevation = (0.55, -0.3), 0.0  # back over the floor
    _run(clock, bus, comm, 0.1, t)
    assert _lands(seen) == 1


def test_the_move_is_bounded_in_time():
    clock, bus, comm, _fusion, seen, t = _setup()
    comm.executive.user_land = True
    t = _run(clock, bus, comm, comm.cfg.mission.land_move_timeout_s - 0.5, t)
    assert _lands(seen) == 0
    _run(clock, bus, comm, 1.0, t)
    assert _lands(seen) == 1  # still over the counter: lands there rather than wander


def test_no_move_on_an_untrusted_pose_or_from_far_away():
    clock, bus, comm, fusion, seen, t = _setup()
    fusion.std = None  # the scale is not trusted: the pose may be metres off
    comm.executive.user_land = True
    _run(clock, bus, comm, 0.1, t)
    assert _lands(seen) == 1 and not any(e.name == "landing_to_floor" for e in seen)

    clock, bus, comm, fusion, seen, t = _setup()
    fusion.xy = (0.5 + comm.cfg.mission.land_floor_max_m + 0.5, -0.3)
    comm.executive.user_land = True
    _run(clock, bus, comm, 0.1, t)
    assert _lands(seen) == 1 and not any(e.name == "landing_to_floor" for e in seen)


def test_over_the_floor_it_lands_at_once():
    clock, bus, comm, fusion, seen, t = _setup()
    fusion.elevation = 0.0
    comm.executive.user_land = True
    _run(clock, bus, comm, 0.1, t)
    assert _lands(seen) == 1 and not any(e.name == "landing_to_floor" for e in seen)
