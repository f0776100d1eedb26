"""Closed loop on the product's one loop (issue 12): the ``Mission`` that ``explore`` flies,
around the simulator behind the ``Drone`` seam, scripted as ``monoexplore bench control``
scripts it -- take-off and autoInit, the hold in READY, the square as the mission's own tasks,
three seconds with the lens covered, landing. No second harness: the SLAM, the filter, the
PID, autoInit and the communication node are the ones a mission runs, so an action autoInit
asks for that the mission drops, or a gain the loop ignores, shows here.

Truth enters only through the benchmark's scorer (evaluation), never the mission."""

from __future__ import annotations

import pytest

from monoexplore.bench.control import ControlScript, bench_control
from monoexplore.mission.config import mission_config_from

#: one lap of the 1 m square after the bench's 20 s hold, the inline mapper (deterministic).
#: (With an 8 s hold the map was too young: tracking was lost in 3 of the 4 moves -- the
#: mission recovered each time, but reached 1 corner.)
CONFIG = {"inline_mapper": True, "explore": {"static": {"square_m": 1.0, "square_laps": 1}}}
SCRIPT = ControlScript(init_timeout_s=60.0, square_timeout_s=60.0, pre_blind_s=2.0,
                       blind_s=3.0, settle_s=2.0)


@pytest.fixture(scope="module")
def flight() -> dict:
    return bench_control("airlab", 1, config=mission_config_from(CONFIG), script=SCRIPT)


@pytest.mark.slow
def test_autoinit_on_the_mission_loop_initialises_aligns_and_scales_the_map(flight) -> None:
    states = flight["mission_states"]
    assert states[0] == "initialising>hovering (init_done)", states
    assert flight["events"].get("slam_aligned", 0) >= 1
    assert flight["scale_error"] is not None and flight["scale_error"] < 0.10
    assert flight["hold_point"] is not None  # READY: the mission's hold after autoInit


@pytest.mark.slow
def test_the_mission_holds_its_point_and_flies_the_square_as_its_tasks(flight) -> None:
    assert flight["hold_rmse_m"] < 0.12  # the true drone about the hold point
    assert flight["square_tasks_sent"] >= 4
    reached, total = (int(v) for v in flight["square_corners_reached"].split("/"))
    assert total == 4 and reached >= 3, flight["square_corners_reached"]
    assert flight["square_rmse_m"] < 0.2  # off the segment between the corners
    states = flight["mission_states"]  # a loss on the way is the mission's to recover
    lost = [i for i, t in enumerate(states) if t.endswith("(tracking_lost)")]
    assert len(lost) <= 1 and all(states[i + 2].endswith("(tracking_regained)") for i in lost)


@pytest.mark.slow
def test_covered_lens_dead_reckons_then_lands_without_touching_anything(flight) -> None:
    assert flight["deadreckon_drift_m"] < 0.3  # 3 s on navdata and the altimeter alone
    assert flight["landed"] and flight["collisions"] == 0
