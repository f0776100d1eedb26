"""Identification of c1..c8 and the control delay from a flight flown by a motion model with
known, non-default constants (the lead will replay recorded simulator flights through it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _synth_drone import MS, SynthConfig, SynthDrone
from monoexplore.errors import DatasetError
from monoexplore.fusion.config import MotionModelParams, ProcessNoise, VelocityFrame
from monoexplore.fusion.identify import flight_log_from_messages, identify
from monoexplore.messages import CmdVel, Navdata

TRUE = MotionModelParams(c1=0.7, c2=14.0, c3=8.0, c4=math.radians(15), c5=6.0,
                         c6=math.radians(70), c7=2.0, c8=0.7, descent_factor=1.3,
                         tilt_command_limit=1.0)


def _record(seconds: float, seed: int = 0):
    sc = SynthConfig(params=TRUE, seed=seed, control_delay_ms=60.0,
                     process=ProcessNoise(accel_xy_mps2=0.05, accel_z_mps2=0.05,
                                          attitude_rate_radps=0.01, yaw_accel_radps2=0.05),
                     sigma_att=math.radians(0.4), sigma_yaw=math.radians(0.1), sigma_vel=0.03)
    d = SynthDrone(sc)
    rng = np.random.default_rng(seed)
    navdata, commands = [], []
    hold = 0
    cmd = CmdVel()
    while d.t_ns < seconds * 1e9:
        if hold <= 0:
            v = rng.uniform([-0.6, -0.6, -0.5, -0.6], [0.6, 0.6, 0.5, 0.6])
            cmd, hold = CmdVel(*v), int(rng.integers(25, 75))
        d.send(cmd)
        commands.append((d.t_ns, cmd))
        navdata += [m for _, m in d.spin(20 * MS) if isinstance(m, Navdata)]
        hold -= 1
    return navdata, commands


def test_recovers_known_constants_and_the_control_delay() -> None:
    nav, cmds = _record(60.0)
    res = identify(flight_log_from_messages(nav, cmds, VelocityFrame.BODY))
    assert res.control_delay_ms == pytest.approx(60.0, abs=10.0)
    got, want = res.params, TRUE
    for name in ("c1", "c2", "c3", "c4", "c5", "c6", "c7", "c8", "descent_factor"):
        assert getattr(got, name) == pytest.approx(getattr(want, name), rel=0.08), name
    assert res.segments > 10 and res.rms["attitude"] < math.radians(1.0)


def test_a_log_without_commanded_flight_is_refused() -> None:
    nav, _ = _record(3.0)
    with pytest.raises(DatasetError, match="no usable segment"):
        identify(flight_log_from_messages(nav, []))
    with pytest.raises(DatasetError, match="at least 10"):
        flight_log_from_messages(nav[:3], [])
