"""SimDrone behind the Drone protocol, the truth probe and the privileged follower (sim.drone)."""

from __future__ import annotations

import importlib.util
import inspect
import logging
import math

import numpy as np
import pytest

from monoexplore.clock import s_to_ns
from monoexplore.config import from_mapping, to_mapping
from monoexplore.drone.interface import Drone
from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.messages import Altimeter, CmdVel, FlightState, Image, Navdata
from monoexplore.sim.drone import SimConfig, SimDrone, make_sim_drone
from monoexplore.sim.dynamics import DynamicsConfig
from monoexplore.sim.fake_scene import ConstantRenderer, FakeBox, FakeScene
from monoexplore.sim.privileged import TrajectoryFollower, fly_reference
from monoexplore.sim.sensors import SensorConfig

S = 1_000_000_000
DESK = FakeBox(1.0, 2.0, -0.5, 0.5, 0.75)


def make(seed: int = 0, render: bool = False, **cfg) -> SimDrone:
    scene = FakeScene(boxes=(DESK,))  # floor z = 0, wall at x = 3, desk 0.75 m high
    renderer = ConstantRenderer(ardrone_front_camera()) if render else None
    return SimDrone(scene, renderer, (0.0, 0.0), 0.0, SimConfig(seed=seed, **cfg))


def airborne(seed: int = 0, **cfg) -> SimDrone:
    d = make(seed, **cfg)
    d.takeoff()
    d.spin(6 * S)
    assert d.truth.flight_state is FlightState.HOVERING
    return d


# --- take-off, hover, landing ------------------------------------------------------------------


def test_takeoff_reaches_one_metre_and_hovers():
    d = make()
    assert d.truth.flight_state is FlightState.LANDED
    assert d.truth.position[2] == pytest.approx(0.06)  # resting on the floor
    d.takeoff()
    msgs = d.spin(6 * S)
    assert d.truth.flight_state is FlightState.HOVERING
    assert d.truth.position[2] == pytest.approx(1.0, abs=0.06)
    nav = [m for m in msgs if isinstance(m, Navdata)]
    assert nav[0].state is FlightState.TAKING_OFF and nav[-1].state is FlightState.HOVERING
    alt = [m.range_m for m in msgs if isinstance(m, Altimeter)]
    assert np.mean(alt[-10:]) == pytest.approx(1.0, abs=0.06)
    x0 = d.truth.position[:2].copy()
    d.spin(5 * S)
    assert np.linalg.norm(d.truth.position[:2] - x0) < 0.3  # auto-hover holds (drifts a little)
    assert d.truth.collisions == 0


def test_land_descends_and_stops_the_flight_clock():
    d = airborne()
    d.land()
    d.spin(4 * S)
    assert d.truth.flight_state is FlightState.LANDED
    assert d.truth.position[2] == pytest.approx(0.06, abs=1e-6)
    assert d.truth.collisions == 0  # touching the floor while landing is not a collision
    t = d.truth.flight_time_s
    d.spin(2 * S)
    assert d.truth.flight_time_s == t
    assert 6.0 < t < 10.0


def test_landing_on_the_desk_rests_on_its_top():
    d = airborne()
    d.send(CmdVel(linear_x=0.2))
    while d.truth.position[0] < 1.3:
        d.spin(S // 20)
    d.send(CmdVel())
    d.spin(2 * S)
    d.land()
    d.spin(4 * S)
    assert d.truth.flight_state is FlightState.LANDED
    assert d.truth.position[2] == pytest.approx(0.75 + 0.06, abs=1e-6)


# --- collisions --------------------------------------------------------------------------------


def fly_to_wall(tilt: float) -> SimDrone:
    d = airborne()
    d.send(CmdVel(linear_x=tilt))
    for _ in range(200):
        d.spin(S // 20)
        if d.truth.collisions:
            break
    d.spin(2 * S)  # keep pressing into the wall
    return d


def test_gentle_wall_contact_is_one_collision_not_a_crash():
    d = fly_to_wall(0.12)
    assert d.truth.collisions == 1
    (event,) = d.truth.collision_events
    assert event.surface == "wall" and 0.0 < event.impact_speed_mps < 1.0
    assert not d.truth.crashed
    assert d.truth.position[0] == pytest.approx(3.0 - 0.26, abs=0.01)  # pressed against it
    assert 0.2 < d.truth.min_clearance_m <= 0.26 + 1e-3  # the wall (or the desk top, flown over)


def test_hard_wall_hit_crashes_and_ends_the_flight():
    d = fly_to_wall(1.0)
    assert d.truth.crashed and d.truth.flight_state is FlightState.CRASHED
    assert d.truth.collision_events[0].crash
    assert d.truth.collision_events[0].impact_speed_mps > 1.0
    assert d.truth.position[2] == pytest.approx(0.06, abs=1e-6)  # fell to the floor
    d.takeoff()
    d.send(CmdVel(linear_z=1.0))
    d.spin(S)
    assert d.truth.crashed and d.truth.position[2] == pytest.approx(0.06, abs=1e-6)
    assert d.truth.collisions == 1


def test_emergency_falls_and_lands_on_the_floor():
    d = airborne()
    d.emergency()
    d.spin(S // 5)
    assert d.truth.flight_state is FlightState.EMERGENCY
    assert d.truth.velocity[2] < -1.5
    d.spin(S)
    assert d.truth.flight_state is FlightState.LANDED
    assert d.truth.position[2] == pytest.approx(0.06, abs=1e-6)
    # the uncontrolled touchdown counts as a collision (an impact), but is never a crash
    (event,) = d.truth.collision_events
    assert event.surface == "floor" and event.impact_speed_mps > 3.0 and not event.crash


# --- commands ----------------------------------------------------------------------------------


def test_nan_command_is_rejected_and_the_drone_hovers(caplog):
    d = airborne()
    d.send(CmdVel(linear_x=0.5))
    d.spin(S // 2)
    assert d.truth.flight_state is FlightState.FLYING
    with caplog.at_level(logging.WARNING):
        d.send(CmdVel(linear_x=math.nan, angular_z=0.2))
        d.send(CmdVel(linear_y=math.inf))
    assert "non-finite" in caplog.text
    d.spin(S // 10)
    assert d.truth.flight_state is FlightState.HOVERING
    d.spin(3 * S)
    assert np.linalg.norm(d.truth.velocity) < 0.1
    assert all(math.isfinite(v) for v in d.truth.position)


def test_commands_are_clipped_to_the_limits():
    d = airborne(dynamics=DynamicsConfig(disturbance_accel_mps2=0.0))
    d.send(CmdVel(linear_x=5.0, angular_z=-3.0))
    d.spin(S)
    assert d.truth.pitch == pytest.approx(math.radians(12.0), rel=1e-3)
    assert d.truth.yaw_rate == pytest.approx(-math.radians(100.0), rel=1e-3)


def test_bad_arguments_are_clear_errors():
    d = make()
    with pytest.raises(MonoexploreError, match="CmdVel"):
        d.send((0.1, 0, 0, 0))  # type: ignore[arg-type]
    with pytest.raises(MonoexploreError, match=">= 0"):
        d.spin(-1)
    with pytest.raises(MonoexploreError, match="integer nanoseconds"):
        d.spin(0.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="navdata_rate_hz"):
        SimConfig(sensors=SensorConfig(navdata_rate_hz=400.0))  # faster than physics


# --- message stream ----------------------------------------------------------------------------


def test_spin_returns_arrived_messages_in_arrival_order_and_advances_the_clock():
    cfg = SensorConfig()
    latency = {Image: cfg.camera_latency_s, Navdata: cfg.navdata_latency_s,
               Altimeter: cfg.altimeter_latency_s}  # fmt: skip
    d = make(render=True)
    d.takeoff()
    d.spin(123_456_789)
    assert d.clock.now_ns() == 123_456_789
    msgs = d.spin(S)
    now = d.clock.now_ns()
    assert now == S + 123_456_789
    arrivals = [m.header.stamp_ns + s_to_ns(latency[type(m)]) for m in msgs]
    assert arrivals == sorted(arrivals)
    assert all(123_456_789 - 5_000_000 < a <= now for a in arrivals)
    assert {type(m) for m in msgs} == {Image, Navdata, Altimeter}
    assert d.spin(0) == []


def signature(msgs):
    out = []
    for m in msgs:
        if isinstance(m, Image):
            out.append(("img", m.header.seq, m.header.stamp_ns, int(m.data.sum())))
        elif isinstance(m, Navdata):
            out.append(("nav", m.header.stamp_ns, m.roll_rad, m.yaw_rad, m.vx_mps, m.state))
        else:
            out.append(("alt", m.header.stamp_ns, m.range_m))
    return out


def scripted(seed: int):
    d = make(seed, render=True)
    d.takeoff()
    msgs = d.spin(4 * S)
    d.send(CmdVel(linear_x=0.3, angular_z=0.2))
    msgs += d.spin(2 * S)
    return signature(msgs), d.truth.position


def test_same_seed_gives_identical_streams():
    (a, pa), (b, pb), (c, pc) = scripted(5), scripted(5), scripted(6)
    assert a == b and np.array_equal(pa, pb)
    assert a != c and not np.array_equal(pa, pc)


# --- the Drone protocol and the separate truth interface ---------------------------------------


def test_simdrone_satisfies_the_drone_protocol_and_hides_ground_truth():
    d = make()
    assert isinstance(d, Drone)
    protocol = {n for n in dir(Drone) if not n.startswith("_")}
    assert protocol == {"clock", "camera", "takeoff", "land", "emergency", "send", "spin"}
    extra = {n for n in dir(d) if not n.startswith("_")} - protocol
    # truth: the separate evaluation interface; the fault hooks reach the injector only
    # through SimFaultHooks (tests/test_backends.py), never the mission
    assert extra == {"truth", "config", "close", "set_wind", "kill_render_worker",
                     "worker_status"}
    assert not hasattr(Drone, "truth")
    assert "truth" not in inspect.getsource(Drone).replace("ground truth", "")
    for name in ("position", "T_world_cam", "velocity"):
        assert not hasattr(d, name)


def test_truth_probe_reports_pose_path_and_time():
    d = airborne(dynamics=DynamicsConfig(disturbance_accel_mps2=0.0))
    t = d.truth
    T = t.T_world_body
    np.testing.assert_allclose(T[:3, 3], t.position)
    Tc = t.T_world_cam
    np.testing.assert_allclose(Tc[:3, 2], T[:3, 0], atol=1e-12)  # optical z = body forward
    np.testing.assert_allclose(Tc[:3, 3], t.position + 0.12 * T[:3, 0], atol=1e-12)
    p0, l0 = t.position.copy(), t.path_length_m
    assert l0 == pytest.approx(0.94, abs=0.1)  # the climb
    d.send(CmdVel(linear_y=0.2))
    d.spin(2 * S)
    assert t.path_length_m - l0 >= np.linalg.norm(t.position - p0) - 1e-9
    assert t.position[1] > p0[1] + 0.2  # moved left (+y)
    assert t.flight_time_s == pytest.approx(8.0, abs=0.01)
    assert t.time_s == pytest.approx(8.0)
    assert t.min_clearance_m == pytest.approx(1.0, abs=0.05)  # the desk edge is 1 m ahead
    assert 98.0 < t.battery_pct < 100.0


# --- the privileged trajectory follower --------------------------------------------------------


def test_trajectory_follower_tracks_a_gentle_circle():
    d = airborne(seed=2)
    p0 = d.truth.position.copy()

    def ref(t: float):
        a = 0.35 * t
        return (p0[0] + 0.8 * math.sin(a), p0[1] + 0.8 * (1 - math.cos(a)),
                1.0 + 0.2 * math.sin(0.3 * t), 0.6 * math.sin(0.2 * t))  # fmt: skip

    f = TrajectoryFollower(d.truth, ref)
    errors = []
    for k in range(20):  # 20 s, checking once a second
        fly_reference(d, f, 1.0, 0.02, t0_s=float(k))
        r = ref(k + 1.0)
        errors.append(np.linalg.norm(d.truth.position - np.array(r[:3])))
        assert abs(math.remainder(d.truth.yaw - r[3], math.tau)) < 0.1
    assert max(errors[2:]) < 0.1
    assert d.truth.collisions == 0


def test_sim_config_loads_from_a_mapping():
    cfg = from_mapping(SimConfig, {"seed": 3, "dynamics": {"crash_speed_mps": 1.5}})
    assert cfg.seed == 3 and cfg.dynamics.crash_speed_mps == 1.5
    assert from_mapping(SimConfig, to_mapping(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"sensors\.bogus"):
        from_mapping(SimConfig, {"sensors": {"bogus": 1}})


# --- integration with the MuJoCo scene ---------------------------------------------------------

_HAVE_REAL = all(
    importlib.util.find_spec(m) is not None
    for m in ("monoexplore.sim.scene", "monoexplore.sim.render", "monoexplore.world.loader")
)


@pytest.mark.skipif(not _HAVE_REAL, reason="RoomScene / MujocoRenderer / load_room not built yet")
def test_make_sim_drone_flies_in_a_real_room():
    d = make_sim_drone("bare", seed=3)
    assert isinstance(d, Drone)
    d.takeoff()
    msgs = d.spin(5 * S)
    assert d.truth.flight_state is FlightState.HOVERING
    assert d.truth.position[2] == pytest.approx(1.0, abs=0.08)
    images = [m for m in msgs if isinstance(m, Image)]
    assert len(images) > 100
    assert images[-1].data.shape == (360, 640, 3) and images[-1].data.std() > 1.0
    assert d.truth.min_clearance_m is not None and d.truth.min_clearance_m > 0.3
    assert d.truth.collisions == 0
    d.close()
    d.close()  # idempotent
