"""Flight dynamics, inner controller, flight-state machine, contacts, battery (sim.dynamics)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from monoexplore.config import from_mapping
from monoexplore.errors import ConfigError
from monoexplore.messages import CmdVel, FlightState
from monoexplore.sim.battery import Battery, BatteryConfig, battery_drain_pct_per_s
from monoexplore.sim.collision import ContactTracker, Touch
from monoexplore.sim.dynamics import (
    DynamicsConfig,
    QuadrotorDynamics,
    first_order_gain,
    tilt_acceleration,
)
from monoexplore.sim.fake_scene import FakeScene
from monoexplore.sim.flight_states import TRANSITIONS, FlightEvent, next_flight_state
from monoexplore.sim.sensors import BottomFlow, SensorConfig, sensor_rng

QUIET = DynamicsConfig(disturbance_accel_mps2=0.0)  # deterministic responses
E1 = 1.0 - math.exp(-1.0)  # 63.2 %


def hovering(cfg: DynamicsConfig = QUIET, z: float = 1.0, yaw: float = 0.0) -> QuadrotorDynamics:
    """Dynamics already at take-off height: one step ends the take-off."""
    dyn = QuadrotorDynamics(cfg, position=(0.0, 0.0, z), yaw=yaw)
    assert dyn.request(FlightEvent.TAKEOFF)
    dyn.step(CmdVel(), ground_range_m=cfg.takeoff_height_m)
    assert dyn.flight_state is FlightState.HOVERING
    return dyn


def run(dyn: QuadrotorDynamics, cmd: CmdVel, seconds: float, **kw) -> None:
    for _ in range(round(seconds / dyn.config.physics_dt_s)):
        dyn.step(cmd, **kw)


# --- step responses ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cmd", "attr", "tau", "limit"),
    [
        (CmdVel(linear_x=1.0), "pitch", QUIET.tau_attitude_s, QUIET.max_tilt_rad),
        (CmdVel(linear_y=1.0), "roll", QUIET.tau_attitude_s, -QUIET.max_tilt_rad),
        (CmdVel(linear_x=-0.5), "pitch", QUIET.tau_attitude_s, -0.5 * QUIET.max_tilt_rad),
        (CmdVel(angular_z=1.0), "yaw_rate", QUIET.tau_yaw_rate_s, QUIET.max_yaw_rate_radps),
        (CmdVel(angular_z=-1.0), "yaw_rate", QUIET.tau_yaw_rate_s, -QUIET.max_yaw_rate_radps),
        (CmdVel(linear_z=1.0), "vz", QUIET.tau_climb_s, QUIET.max_climb_mps),
        (CmdVel(linear_z=-1.0), "vz", QUIET.tau_climb_s, -QUIET.max_climb_mps),
    ],
)
def test_first_order_step_reaches_63_percent_at_tau_and_saturates(cmd, attr, tau, limit):
    dyn = hovering()
    run(dyn, cmd, tau)
    assert getattr(dyn.state, attr) == pytest.approx(E1 * limit, rel=0.01)
    run(dyn, cmd, 15 * tau)
    assert getattr(dyn.state, attr) == pytest.approx(limit, rel=1e-4)
    assert dyn.flight_state is FlightState.FLYING


def test_real_limits_are_the_ardrone_ones():
    cfg = DynamicsConfig()
    assert math.degrees(cfg.max_tilt_rad) == pytest.approx(12.0)
    assert cfg.max_climb_mps == pytest.approx(0.7)
    assert math.degrees(cfg.max_yaw_rate_radps) == pytest.approx(100.0)


def test_first_order_gain_is_exact_discretisation():
    k = first_order_gain(0.005, 0.1)
    x = 0.0
    for _ in range(20):
        x += k * (1.0 - x)
    assert x == pytest.approx(E1, rel=1e-12)


# --- tilt -> acceleration ----------------------------------------------------------------------


def test_tilt_acceleration_is_g_tan_rotated_by_yaw():
    g, t = 9.81, math.radians(10)
    assert tilt_acceleration(0.0, t, 0.0, g) == pytest.approx((g * math.tan(t), 0.0))
    assert tilt_acceleration(-t, 0.0, 0.0, g) == pytest.approx((0.0, g * math.tan(t)))
    ax, ay = tilt_acceleration(0.0, t, math.pi / 2, g)  # nose down while facing +y
    assert (ax, ay) == pytest.approx((0.0, g * math.tan(t)), abs=1e-12)


@pytest.mark.parametrize(
    ("yaw", "cmd", "direction"),
    [
        (0.0, CmdVel(linear_x=1.0), (1.0, 0.0)),
        (0.0, CmdVel(linear_y=1.0), (0.0, 1.0)),
        (math.pi / 2, CmdVel(linear_x=1.0), (0.0, 1.0)),  # forward = +y after yawing left
        (math.pi / 2, CmdVel(linear_y=1.0), (-1.0, 0.0)),  # left = -x
        (-math.pi / 4, CmdVel(linear_x=-1.0), (-math.sqrt(0.5), math.sqrt(0.5))),
    ],
)
def test_commands_accelerate_in_the_body_frame(yaw, cmd, direction):
    dyn = hovering(yaw=yaw)
    run(dyn, cmd, 1.0)
    v = np.array([dyn.state.vx, dyn.state.vy])
    assert v @ np.array(direction) / np.linalg.norm(v) == pytest.approx(1.0, abs=1e-6)
    s = dyn.state  # the acceleration law D5 with drag, exactly
    vx0, vy0 = s.vx, s.vy
    dyn.step(cmd)
    ax, ay = tilt_acceleration(s.roll, s.pitch, s.yaw, QUIET.gravity_mps2)
    assert s.ax == pytest.approx(ax - QUIET.drag_per_s * vx0, abs=1e-12)
    assert s.ay == pytest.approx(ay - QUIET.drag_per_s * vy0, abs=1e-12)


def test_top_speed_is_set_by_drag():
    dyn = hovering()
    run(dyn, CmdVel(linear_x=1.0), 15.0)
    top = QUIET.gravity_mps2 * math.tan(QUIET.max_tilt_rad) / QUIET.drag_per_s
    assert dyn.state.vx == pytest.approx(top, rel=0.01)


# --- auto-hover --------------------------------------------------------------------------------


def test_auto_hover_brakes_to_zero_velocity_with_a_perfect_estimate():
    dyn = hovering()
    dyn.state.vx, dyn.state.vy = 1.0, -0.5
    run(dyn, CmdVel(), 3.0)
    assert math.hypot(dyn.state.vx, dyn.state.vy) < 0.02
    assert dyn.flight_state is FlightState.HOVERING


def test_auto_hover_with_noisy_flow_drifts_only_a_little():
    """Flow bias sigma_b = 0.015 m/s, tau 2 s; drift std ~ sqrt(2 sigma_b^2 tau T) + wind."""
    dyn = hovering(DynamicsConfig())
    flow = BottomFlow(SensorConfig(), 0.005, sensor_rng(3, "flow"))
    for _ in range(round(20.0 / 0.005)):
        s = dyn.state
        dyn.step(CmdVel(), flow_body=flow.estimate)
        flow.step(*s.body_velocity(), plain=False)
    drift = math.hypot(dyn.state.x, dyn.state.y)
    assert 0.001 < drift < 0.6  # it does drift, but stays near (3 sigma ~ 0.6 m at 20 s)
    assert abs(dyn.state.z - 1.0) < 0.01


# --- flight-state machine ----------------------------------------------------------------------


def test_transition_table_lifecycle():
    S, E = FlightState, FlightEvent
    path = [
        (S.LANDED, E.TAKEOFF, S.TAKING_OFF),
        (S.TAKING_OFF, E.CLIMB_DONE, S.HOVERING),
        (S.HOVERING, E.MOVE, S.FLYING),
        (S.FLYING, E.HOVER, S.HOVERING),
        (S.HOVERING, E.LAND, S.LANDING),
        (S.LANDING, E.TOUCHDOWN, S.LANDED),
        (S.FLYING, E.EMERGENCY, S.EMERGENCY),
        (S.EMERGENCY, E.TOUCHDOWN, S.LANDED),
        (S.FLYING, E.CRASH, S.CRASHED),
        (S.FLYING, E.BATTERY_EMPTY, S.LANDING),
    ]
    for state, event, expected in path:
        assert next_flight_state(state, event) is expected
    assert not any(s is S.CRASHED for s, _ in TRANSITIONS)  # crashed is final


@pytest.mark.parametrize(
    ("state", "event"),
    [
        (FlightState.LANDED, FlightEvent.LAND),
        (FlightState.LANDED, FlightEvent.EMERGENCY),
        (FlightState.HOVERING, FlightEvent.TAKEOFF),
        (FlightState.LANDING, FlightEvent.TAKEOFF),
        (FlightState.CRASHED, FlightEvent.TAKEOFF),
        (FlightState.EMERGENCY, FlightEvent.LAND),
    ],
)
def test_illegal_transitions_are_refused(state, event):
    assert next_flight_state(state, event) is None
    dyn = QuadrotorDynamics(QUIET)
    dyn.flight_state = state
    assert dyn.request(event) is False
    assert dyn.flight_state is state


def test_commands_are_ignored_while_taking_off_and_take_off_reaches_height():
    dyn = QuadrotorDynamics(QUIET, position=(0.0, 0.0, 0.06))
    dyn.request(FlightEvent.TAKEOFF)
    for _ in range(round(8.0 / QUIET.physics_dt_s)):
        dyn.step(CmdVel(linear_x=1.0) if dyn.flight_state is FlightState.TAKING_OFF else CmdVel())
    assert dyn.flight_state is FlightState.HOVERING
    assert abs(dyn.state.x) < 1e-9  # the forward command during take-off had no effect
    assert dyn.state.z == pytest.approx(QUIET.takeoff_height_m, abs=0.05)


def test_emergency_cuts_motors_and_falls_to_the_floor():
    scene = FakeScene()
    dyn = hovering()
    assert dyn.request(FlightEvent.EMERGENCY)
    t = 0.3
    for _ in range(round(t / QUIET.physics_dt_s)):
        dyn.step(CmdVel(linear_z=1.0))  # ignored: motors are off
    # free fall (semi-implicit Euler is exact to g t dt / 2)
    assert dyn.state.z == pytest.approx(1.0 - 0.5 * 9.81 * t * t, abs=9.81 * t * 0.005)
    for k in range(200):
        dyn.step(CmdVel())
        dyn.apply_contacts(scene.hull_contacts(np.array([0, 0, dyn.state.z]), 0.0), k)
    assert dyn.flight_state is FlightState.LANDED
    assert dyn.state.z == pytest.approx(QUIET.hull_half_height_m, abs=1e-9)
    assert dyn.state.vz == 0.0


def test_hard_impact_crashes_and_a_soft_one_does_not():
    scene = FakeScene()  # wall at x = 3
    for speed, crashed in ((0.5, False), (1.5, True)):
        dyn = hovering()
        dyn.state.x, dyn.state.vx = 2.73, speed
        events = []
        for k in range(20):
            dyn.step(CmdVel(linear_x=0.01))
            s = dyn.state
            events += dyn.apply_contacts(scene.hull_contacts(np.array([s.x, s.y, s.z]), 0.0), k)
        assert len(events) == 1 and events[0].surface == "wall"
        assert events[0].crash is crashed
        assert (dyn.flight_state is FlightState.CRASHED) is crashed
        assert dyn.state.x <= 3.0 - scene.r + 1e-9  # pushed out of the wall


def test_contact_tracker_counts_rising_edges_per_surface():
    tr = ContactTracker(release_s=0.1)
    wall, floor = Touch("wall", 0.0, 0.3), Touch("floor", 1.0, 0.1)
    assert tr.new_touches([wall], 0) == [wall]
    assert tr.new_touches([wall, floor], 5_000_000) == [floor]  # wall still touching
    assert tr.new_touches([], 10_000_000) == []
    assert tr.new_touches([wall], 50_000_000) == []  # released for < 0.1 s: same contact
    assert tr.new_touches([wall], 300_000_000) == [wall]  # released > 0.1 s: a new one


# --- battery -----------------------------------------------------------------------------------


def test_battery_lasts_10_to_12_minutes_of_hover_then_forced_landing():
    cfg = DynamicsConfig(physics_dt_s=0.02)  # coarser step: drain does not depend on it
    dyn = hovering(cfg)
    t = 0.0
    while dyn.flight_state is FlightState.HOVERING and t < 900.0:
        dyn.step(CmdVel(), ground_range_m=dyn.state.z)
        t += cfg.physics_dt_s
    assert 600.0 <= t <= 720.0
    assert dyn.flight_state is FlightState.LANDING
    assert dyn.request(FlightEvent.TAKEOFF) is False  # empty: the firmware refuses


def test_battery_drains_faster_when_maneuvering_and_slowly_when_idle():
    cfg = BatteryConfig()
    hover = battery_drain_pct_per_s(cfg, True, 0.0)
    assert hover == pytest.approx(100.0 / cfg.hover_endurance_s)
    assert battery_drain_pct_per_s(cfg, True, 1.0) > hover
    assert battery_drain_pct_per_s(cfg, True, 5.0) == battery_drain_pct_per_s(cfg, True, 1.0)
    assert battery_drain_pct_per_s(cfg, False, 0.0) < 0.02 * hover
    b = Battery(cfg)
    b.step(10.0, motors_on=False, effort=0.0)
    assert 99.9 < b.pct < 100.0


# --- configuration -----------------------------------------------------------------------------


def test_configs_reject_bad_values_with_named_fields():
    with pytest.raises(ConfigError, match="tau_attitude_s"):
        DynamicsConfig(tau_attitude_s=0.0)
    with pytest.raises(ConfigError, match="max_tilt_rad"):
        DynamicsConfig(max_tilt_rad=1.0)
    with pytest.raises(ConfigError, match="hover_endurance_s"):
        BatteryConfig(hover_endurance_s=-1.0)
    with pytest.raises(ConfigError, match="unknown config key"):
        from_mapping(DynamicsConfig, {"max_tilt_deg": 12})
    cfg = from_mapping(DynamicsConfig, {"crash_speed_mps": 2})
    assert cfg == dataclasses.replace(DynamicsConfig(), crash_speed_mps=2.0)
