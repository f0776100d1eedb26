"""The horizontal disturbance observer (control/disturbance.py, issue 14): exact model data, the
simulated drone under a steady drift, and what the control node does with the estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monoexplore.control.disturbance import (
    DisturbanceConfig,
    DisturbanceObserver,
    tilt_acceleration,
)
from monoexplore.errors import ConfigError
from monoexplore.geometry.transforms import to_map
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Navdata
from monoexplore.sim.drone import SimConfig, SimDrone
from monoexplore.sim.fake_scene import FakeScene

S = 1_000_000_000
G = 9.81
DT_NS = 5_000_000  # navdata at 200 Hz


def nav(t_ns: int, v_heading=(0.0, 0.0), roll=0.0, pitch=0.0, yaw=0.0,
        state=FlightState.HOVERING) -> Navdata:
    return Navdata(Header(0, t_ns, "base_link"), roll, pitch, yaw, v_heading[0], v_heading[1],
                   0.0, 1.0, 90.0, state)


def model_flight(w=(0.3, -0.2), yaw=0.4, pitch=0.02, roll=-0.01, seconds=12.0, c1=0.58,
                 segments=None):
    """Exact data of the observer's own model: a constant tilt and a piecewise-constant force
    (``segments``: ``[(seconds, (wx, wy)), ...]``, else ``w`` for ``seconds``), Euler-integrated
    at the navdata rate (heading-frame velocities reported)."""
    a = to_map(tilt_acceleration(roll, pitch), yaw)
    v, out, k = [0.0, 0.0], [], 0
    c, s = math.cos(yaw), math.sin(yaw)
    for length, force in segments or [(seconds, w)]:
        for _ in range(int(length * 200)):
            for i in range(2):
                v[i] += DT_NS * 1e-9 * (a[i] - c1 * v[i] + force[i])
            out.append(nav(k * DT_NS, (c * v[0] + s * v[1], -s * v[0] + c * v[1]), roll,
                           pitch, yaw))
            k += 1
    return out


def test_the_estimate_converges_to_the_force_of_exact_model_data():
    obs = DisturbanceObserver()
    for n in model_flight():
        obs.update(n)
    assert obs.w == pytest.approx([0.3, -0.2], abs=2e-3)
    assert obs.engaged and obs.engagements == 1


def test_no_force_gives_no_estimate_and_no_compensation():
    obs = DisturbanceObserver()
    for n in model_flight(w=(0.0, 0.0)):
        obs.update(n)
    assert obs.magnitude < 1e-3 and not obs.engaged
    cmd = CmdVel(0.2, -0.1, 0.3, 0.0)
    assert obs.compensate(cmd, 0.4) == cmd


def test_the_compensating_tilt_cancels_the_force_in_the_body_frame():
    obs = DisturbanceObserver()
    obs.w, obs.engaged = [G * math.tan(math.radians(6.0)) * 0.1, 0.0], True  # small push +x
    tilt = obs.config.max_tilt_rad
    # heading +x: pitch back (negative forward command) by atan(w/g) of the 12 deg unit tilt
    out = obs.compensate(CmdVel(0.0, 0.0, 0.5, 0.0), 0.0)
    assert out.linear_x == pytest.approx(-math.atan(obs.w[0] / G) / tilt)
    assert out.linear_y == pytest.approx(0.0) and out.linear_z == 0.5
    # heading +y (yaw 90 deg): the push +x is from the right: roll right = a left command
    # (roll* = -u_y max_tilt; -g tan(roll) must be -w_left = +w_x)
    out = obs.compensate(CmdVel(0.0, 0.0, 0.5, 0.0), math.pi / 2)
    assert out.linear_x == pytest.approx(0.0, abs=1e-12)
    assert out.linear_y == pytest.approx(math.atan(obs.w[0] / G) / tilt)
    # the acceleration that tilt gives, back through the model, is minus the force
    roll, pitch = -out.linear_y * tilt, out.linear_x * tilt
    a = to_map(tilt_acceleration(roll, pitch), math.pi / 2)
    assert a[0] == pytest.approx(-obs.w[0], rel=1e-3) and a[1] == pytest.approx(0.0, abs=1e-3)


def test_the_compensation_is_bounded_and_commands_are_clipped():
    obs = DisturbanceObserver(DisturbanceConfig(max_compensation_mps2=0.5))
    obs.w, obs.engaged = [3.0, 4.0], True
    fx, fy = obs.force()
    assert math.hypot(fx, fy) == pytest.approx(0.5) and fx / fy == pytest.approx(0.75)
    out = obs.compensate(CmdVel(-0.99, 0.0, 0.0, 0.0), 0.0)
    assert out.linear_x == -1.0


def test_engage_and_release_have_hysteresis():
    obs = DisturbanceObserver(DisturbanceConfig(engage_mps2=0.1, release_mps2=0.06))
    engaged = []
    flight = model_flight(segments=[(12, (0.08, 0.0)), (12, (0.15, 0.0)), (12, (0.08, 0.0)),
                                    (12, (0.03, 0.0))])
    for k, n in enumerate(flight):
        obs.update(n)
        if k % 2400 == 2399:  # the end of each 12 s segment
            engaged.append(obs.engaged)
    # 0.08 is below engage; 0.15 engages; 0.08 is above release: still on; 0.03 releases
    assert engaged == [False, True, True, False] and obs.engagements == 1
    with pytest.raises(ConfigError, match="release_mps2"):
        DisturbanceConfig(engage_mps2=0.05, release_mps2=0.06)


def test_a_decaying_estimate_after_a_gust_never_engages():
    """A 2 s gust of 2 m/s^2 on exact model data: the estimate stays above the threshold for
    more than engage_after_s (it decays from its peak after the gust ends), but it is not a
    force that stands; a steady force of the same start does engage."""
    obs = DisturbanceObserver()
    above = 0
    for n in model_flight(segments=[(2, (2.0, 0.0)), (10, (0.0, 0.0))]):
        obs.update(n)
        above += obs.magnitude > obs.config.engage_mps2
    assert above * DT_NS * 1e-9 > obs.config.engage_after_s and obs.engagements == 0
    steady = DisturbanceObserver()
    for n in model_flight(segments=[(12, (2.0, 0.0))]):
        steady.update(n)
    assert steady.engaged


def test_spikes_nan_gaps_and_the_ground_do_not_make_a_force():
    obs = DisturbanceObserver()
    flight = model_flight(w=(0.0, 0.0), seconds=4.0)
    for k, n in enumerate(flight):
        if k % 50 == 25:  # a velocity spike every 0.25 s
            n = nav(n.header.stamp_ns, (3.0, -3.0))
        if k % 50 == 40:
            n = nav(n.header.stamp_ns, (math.nan, 0.0))
        obs.update(n)
    assert obs.spikes == 16 and obs.magnitude < 0.01 and not obs.engaged
    # a gap re-seeds the velocity (a step across the gap is not an acceleration)
    before = list(obs.w)
    obs.update(nav(flight[-1].header.stamp_ns + S, (1.0, 0.0)))
    assert obs.v == [1.0, 0.0] and obs.w == before
    obs.w, obs.engaged = [0.5, 0.0], True
    obs.update(nav(flight[-1].header.stamp_ns + 2 * S, state=FlightState.LANDED))
    assert obs.w == [0.0, 0.0] and not obs.engaged and obs.v is None


def fly_held(wind, disturbance: DisturbanceConfig, seconds=30.0, wind_for_s=None):
    """The simulated drone held on navdata odometry by the control node (the scale recovery's
    and the tracking-loss WAIT's hold) while the hull is pushed by ``wind`` from 2 s on; the
    drift of its true position from where the hold began, every second."""
    from monoexplore.bus import Bus
    from monoexplore.clock import SimClock
    from monoexplore.control import PidController, Waypoint
    from monoexplore.mission.nodes import ControlNode
    from monoexplore.mission.topics import mission_registry
    from test_mission_nodes import FakeFusion

    d = SimDrone(FakeScene(), None, (0.0, 0.0), 0.0, SimConfig(seed=3))
    d.takeoff()
    d.spin(6 * S)
    bus = Bus(SimClock(), mission_registry())
    ctl = ControlNode(bus, FakeFusion(), PidController(), disturbance=disturbance)
    topics = {Navdata: "/drone/navdata", Altimeter: "/drone/altimeter"}
    start, out = d.truth.position.copy(), []
    for k in range(int(seconds * 50)):
        if k == 100:
            d.set_wind(*wind)
        if wind_for_s is not None and k == 100 + int(wind_for_s * 50):
            d.set_wind(0.0, 0.0)
        for m in d.spin(S // 50):
            if type(m) in topics:
                bus.publish(topics[type(m)], m)
        now = d.clock.now_ns()
        bus.clock.set_ns(now)
        if k == 0:
            ctl.hold(Waypoint(0.0, 0.0, 1.0, 0.0), now, hover_xy=True)
        d.send(ctl.tick(now))
        if k % 50 == 49:
            out.append((d.truth.position - start)[:2])
    return np.array(out), ctl


def test_the_odometry_hold_under_a_steady_drift_keeps_no_standing_offset():
    """The fault catalogue's wind_drift (0.3 m/s^2): the hold's PD alone settles ~0.3 m
    downwind (kp 0.5 per m: ~1 m/s^2 of tilt per metre); with the observed force cancelled
    the drone stays within 0.1 m of where the same flight without wind goes (the odometry's
    own drift, the flow bias, is the same in both: seeded), and the observer engaged once."""
    off = DisturbanceConfig(enabled=False)
    calm, _ = fly_held((0.0, 0.0), off)
    plain, _ = fly_held((0.3, -0.2), off)
    held, ctl = fly_held((0.3, -0.2), DisturbanceConfig())
    calm_on, _ = fly_held((0.0, 0.0), DisturbanceConfig())
    offset = lambda run: np.linalg.norm(run - calm, axis=1)  # noqa: E731
    assert offset(plain)[-10:].min() > 0.25  # the standing offset: ~0.35 m
    assert offset(held)[-10:].max() < 0.1
    assert ctl.disturbance is not None and ctl.disturbance.engagements == 1
    assert np.array_equal(calm_on, calm)  # no wind: nothing engaged, the same flight


@pytest.mark.parametrize("seconds", [1.5, 2.0])
def test_a_gust_is_left_to_the_speed_brake_not_compensated(seconds):
    """The catalogue's wind_gust (1.2 m/s^2 for 1.5 s) and the issue's longest (2 s): nothing
    is compensated and the hold flies as without the observer (compensating it, engaged at
    once, rebounded 0.39 m past the start against 0.13 m without: the estimate lags the
    gust's end)."""
    gust = (1.2 * 0.8, -1.2 * 0.6)
    plain, _ = fly_held(gust, DisturbanceConfig(enabled=False), 20.0, wind_for_s=seconds)
    held, ctl = fly_held(gust, DisturbanceConfig(), 20.0, wind_for_s=seconds)
    eager, eager_ctl = fly_held(gust, DisturbanceConfig(engage_after_s=0.0,
                                                        steady_fraction=0.0), 20.0,
                                wind_for_s=seconds)
    assert ctl.disturbance is not None and ctl.disturbance.engagements == 0
    assert np.array_equal(held, plain)
    assert eager_ctl.disturbance is not None and eager_ctl.disturbance.engagements == 1
    calm, _ = fly_held((0.0, 0.0), DisturbanceConfig(enabled=False), 20.0)
    rebound = lambda run: np.linalg.norm(run - calm, axis=1)[5:].max()  # noqa: E731
    assert rebound(eager) > 1.5 * rebound(plain)


def test_the_odometry_hold_keeps_its_anchor_through_a_change_of_height():
    """The scale recovery's vertical moves change only the target's height: the hold stays
    anchored where it began (re-anchoring at each move let a drone slide 0.3 m over five
    moves into a wall, gen-14); a new x, y anchors anew."""
    from monoexplore.bus import Bus
    from monoexplore.clock import SimClock
    from monoexplore.control import PidController, Waypoint
    from monoexplore.mission.nodes import ControlNode
    from monoexplore.mission.topics import mission_registry
    from test_mission_nodes import FakeFusion

    bus = Bus(SimClock(), mission_registry())
    ctl = ControlNode(bus, FakeFusion(), PidController())
    ctl.hold(Waypoint(0.0, 0.0, 1.0, 0.0), 0, hover_xy=True)
    ctl._odom[:] = (0.3, 0.0)  # slid 0.3 m on the odometry
    ctl.hold(Waypoint(0.0, 0.0, 1.6, 0.0), 1, hover_xy=True)  # the move up
    assert list(ctl._anchor) == [0.0, 0.0]
    ctl.hold(Waypoint(0.5, 0.0, 1.6, 0.0), 2, hover_xy=True)  # somewhere else
    assert list(ctl._anchor) == [0.3, 0.0]
