"""The thesis's altitude check (§5.3): > 0.3 m between SLAM and altimeter -> recalibrate."""

from __future__ import annotations

import pytest

from _states import make_state
from monoexplore.control.altitude_check import altitude_check_step, check_altitude
from monoexplore.control.config import AltitudeCheckConfig
from monoexplore.errors import ConfigError


def test_within_tolerance_is_ok() -> None:
    r = check_altitude(make_state(pos=(0, 0, 1.2), altimeter=1.0, slam_z=1.25))
    assert r.ok and r.difference_m == pytest.approx(0.25) and r.altimeter_height_m == 1.0


def test_large_difference_fails_and_uses_the_slam_height() -> None:
    r = check_altitude(make_state(pos=(0, 0, 1.0), altimeter=1.0, slam_z=1.4))
    assert not r.ok and r.difference_m == pytest.approx(0.4)


def test_the_ground_elevation_counts_over_a_desk() -> None:
    """Over a 0.75 m desk the range is 0.45 m at 1.2 m height: that is not a discrepancy."""
    r = check_altitude(make_state(pos=(0, 0, 1.2), altimeter=0.45, ground=0.75, slam_z=1.2))
    assert r.ok and r.altimeter_height_m == pytest.approx(1.2)


def test_without_an_echo_there_is_nothing_to_check() -> None:
    assert check_altitude(make_state(altimeter=None)).ok


def test_without_slam_the_filter_height_is_checked() -> None:
    assert not check_altitude(make_state(pos=(0, 0, 1.5), altimeter=1.0)).ok


def test_threshold_is_a_parameter() -> None:
    s = make_state(pos=(0, 0, 1.0), altimeter=1.0, slam_z=1.2)
    assert not check_altitude(s, AltitudeCheckConfig(max_difference_m=0.1)).ok
    with pytest.raises(ConfigError):
        AltitudeCheckConfig(max_difference_m=-1.0)


def test_step_recalibrates_the_estimator() -> None:
    from _synth_drone import MS, SynthConfig, SynthDrone, feed
    from monoexplore.fusion import FusionConfig, FusionEvent, StateEstimator
    from monoexplore.fusion.config import VelocityFrame
    from monoexplore.messages import CmdVel

    d = SynthDrone(SynthConfig(seed=5, sigma_slam_pos_m=0.02))
    est = StateEstimator(FusionConfig(velocity_frame=VelocityFrame.BODY))
    for k in range(600):
        cmd = CmdVel(linear_z=0.25 if (k // 150) % 2 == 0 else -0.125)
        d.send(cmd)
        est.on_cmd(cmd, d.t_ns)
        feed(est, d.spin(20 * MS))
        if k == 400:
            assert altitude_check_step(est, d.t_ns) == []  # consistent: nothing to do
            est.link.shift_height(0.5)  # the SLAM height goes wrong
    (ev,) = altitude_check_step(est, d.t_ns)
    assert ev.name == FusionEvent.HEIGHT_RECALIBRATED
    assert ev.detail["slam_delta_m"] == pytest.approx(-0.5, abs=0.1)
    assert check_altitude(est.current_state(d.t_ns)).ok
