"""The PID controller (tum_ardrone's structure) and a closed-loop hold on the synthetic drone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _states import make_state
from monoexplore.control.config import PidGains
from monoexplore.control.pid import (
    PidController,
    Waypoint,
    gaz_command,
    integral_increase,
    to_body,
)
from monoexplore.errors import ConfigError
from monoexplore.messages import CmdVel

MS = 1_000_000


def _pid(target=(0.0, 0.0, 1.0, 0.0), **gains) -> PidController:
    pid = PidController(PidGains(**gains))
    pid.set_target(Waypoint(*target), 0)
    return pid


def test_error_is_rotated_into_the_body_frame() -> None:
    """Target 1 m along map +y: straight ahead when facing +y, to the right when facing -x."""
    pid = _pid((0.0, 1.0, 1.0, math.pi / 2))
    cmd = pid.update(make_state(yaw=math.pi / 2), 0)
    assert cmd.linear_x == pytest.approx(0.5) and cmd.linear_y == pytest.approx(0.0, abs=1e-12)
    pid = _pid((0.0, 1.0, 1.0, math.pi))
    cmd = pid.update(make_state(yaw=math.pi), 0)
    assert cmd.linear_x == pytest.approx(0.0, abs=1e-12) and cmd.linear_y == pytest.approx(-0.5)
    assert to_body(np.array([1.0, 0.0]), math.pi / 2) == pytest.approx((0.0, -1.0))


def test_d_term_brakes_the_estimated_velocity() -> None:
    cmd = _pid().update(make_state(vel=(1.0, 0.0, 0.0)), 0)
    assert cmd.linear_x == pytest.approx(-0.35)
    up = _pid().update(make_state(vel=(0.0, 0.0, 1.0)), 0)
    assert up.linear_z == pytest.approx(-0.1)


def test_climb_is_asymmetric_like_tum_ardrone() -> None:
    g = PidGains()
    assert gaz_command(0.1, 0.0, 0.0, g) == pytest.approx(0.25)  # 0.1 x rise factor 2.5
    assert gaz_command(5.0, 0.0, 0.0, g) == pytest.approx(0.8)  # max rise
    assert gaz_command(-5.0, 0.0, 0.0, g) == pytest.approx(-0.25)  # max drop
    cmd = _pid((0.0, 0.0, 2.0, 0.0)).update(make_state(), 0)
    assert cmd.linear_z == pytest.approx(0.8)


def test_yaw_takes_the_short_way_round() -> None:
    cmd = _pid((0.0, 0.0, 1.0, math.radians(170))).update(make_state(yaw=math.radians(-170)), 0)
    assert cmd.angular_z == pytest.approx(-0.05 * 20.0)  # -20 deg at 0.05 per degree


def test_outputs_are_damped_without_tracking_and_scale() -> None:
    full = _pid((1.0, 0.0, 1.0, 0.0)).update(make_state(), 0)
    blind = _pid((1.0, 0.0, 1.0, 0.0)).update(make_state(good=False), 0)
    unsure = _pid((1.0, 0.0, 1.0, 0.0)).update(make_state(scale_accuracy=0.5), 0)
    assert blind.linear_x == pytest.approx(0.75 * full.linear_x)
    assert unsure.linear_x == pytest.approx(0.5 * full.linear_x)
    assert _pid((9.0, 0.0, 1.0, 0.0)).update(make_state(), 0).linear_x == 1.0  # max_rp


def test_integral_is_bounded_unwinds_and_is_killed_at_the_first_crossing() -> None:
    assert integral_increase(0.0, 5.0, 1.0, 2.5) == 1.0
    assert integral_increase(0.5, -0.1, 1.0, 2.5) == pytest.approx(0.25)
    assert integral_increase(0.1, -0.1, 1.0, 2.5) == 0.0
    pid = _pid((0.0, 0.0, 2.0, 0.0), ki_gaz=0.1)
    for k in range(1, 400):  # 1 m below the target for 4 s: the integral saturates
        pid.update(make_state(pos=(0, 0, 1.0)), k * 10 * MS)
    assert pid._i[2] * 0.1 == pytest.approx(0.2)  # integral_limit_gaz
    pid.update(make_state(pos=(0, 0, 2.1)), 4000 * MS)  # crossed the target
    assert pid._i[2] == 0.0


def test_hovers_without_target_or_with_a_stale_state(caplog) -> None:
    assert PidController().update(make_state(), 0) == CmdVel()
    assert _pid((5.0, 0, 1, 0)).update(make_state(stale=True), 0) == CmdVel()
    assert _pid((5.0, 0, 1, 0)).update(make_state(pos=(np.nan, 0, 1)), 0) == CmdVel()
    assert "hovering" in caplog.text


def test_gains_outside_their_range_are_rejected() -> None:
    with pytest.raises(ConfigError, match="kp_rp"):
        PidGains(kp_rp=2.0)
    with pytest.raises(ConfigError, match="max_gaz_drop"):
        PidGains(max_gaz_drop=0.5)
