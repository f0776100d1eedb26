"""Closed loop on the synthetic drone, no truth in the loop: autoInit, hold a point, fly a
1 m x 1 m square (the shape of ``monoexplore bench control``, on the test's own model)."""

from __future__ import annotations

import numpy as np

from _closed_loop import Loop
from _synth_drone import SynthConfig
from monoexplore.control import TARGET_REACHED, AutoInit, StepStatus, TargetReachedRule, Waypoint
from monoexplore.control.config import TargetConfig
from monoexplore.fusion import FusionConfig
from monoexplore.fusion.config import ProcessNoise, VelocityFrame

CALM = ProcessNoise(accel_xy_mps2=0.1, accel_z_mps2=0.1, attitude_rate_radps=0.05,
                    yaw_accel_radps2=0.2)


def _rmse(track, target: np.ndarray) -> float:
    err = np.array([truth - target for _, _, truth in track])
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def test_hold_and_square_after_autoinit() -> None:
    loop = Loop(SynthConfig(seed=9, sigma_slam_pos_m=0.02, process=CALM),
                FusionConfig(velocity_frame=VelocityFrame.BODY))
    assert loop.run_autoinit(AutoInit()) is StepStatus.DONE
    st = loop.est.current_state(loop.now)
    home = Waypoint(*st.position, st.yaw)
    hold = loop.fly_to(home, 10.0)
    assert _rmse(hold[100:], home.position) < 0.12
    rule = TargetReachedRule(TargetConfig(stay_within_m=0.3, stay_time_s=1.0))
    n_events = len(loop.events)
    corners = [(1, 0), (1, 1), (0, 1), (0, 0)]
    for dx, dy in corners:
        wp = Waypoint(home.x + dx, home.y + dy, home.z, home.yaw)
        track = loop.fly_to(wp, 6.0, rule)
        assert rule.reached, (dx, dy)
        assert np.linalg.norm(track[-1][2] - wp.position) < 0.2
    reached = [e for e in loop.events[n_events:] if e.name == TARGET_REACHED]
    assert len(reached) == len(corners)
