"""The drone seam (issue 12): backends by name, the mission gets only the ``Drone`` protocol,
the simulator's ground truth goes to evaluation alone, capabilities are declared."""

from __future__ import annotations

import pytest

from monoexplore.backends import Backend, DroneCapabilities, DroneHandle, open_backend
from monoexplore.backends.registry import parse_drone_spec
from monoexplore.clock import SimClock
from monoexplore.drone import Drone
from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.messages import CmdVel, Navdata
from monoexplore.mission.runner import Mission


@pytest.fixture(scope="module")
def sim() -> Backend:
    backend = open_backend("sim", "airlab", 3)
    yield backend
    backend.close()


def test_the_mission_receives_a_drone_that_cannot_reach_the_truth(sim) -> None:
    assert isinstance(sim.drone, DroneHandle) and isinstance(sim.drone, Drone)
    assert not hasattr(sim.drone, "truth")
    assert not hasattr(sim.drone, "_scene") and not hasattr(sim.drone, "__dict__")
    with pytest.raises(AttributeError):
        sim.drone.truth  # noqa: B018
    with pytest.raises(AttributeError):
        sim.drone.anything = 1  # slots: nothing can be hung on it either
    mission = Mission(sim.drone, __import__("monoexplore.mission.config").mission.config
                      .MissionConfig())
    try:
        assert mission.drone is sim.drone
        for node in vars(mission).values():
            assert not hasattr(node, "truth") or node is None, node
    finally:
        mission.close()


def test_the_fault_hooks_reach_no_truth_and_blow_on_the_simulated_hull(sim) -> None:
    """Issue 14: fault injection gets the simulator's hooks beside the handle -- wind, a
    render-worker kill, the workers' fates -- and nothing that reads the world."""
    hooks = sim.fault_hooks
    public = {n for n in dir(hooks) if not n.startswith("_")}
    assert public == {"set_wind", "kill_render_worker", "worker_status"}
    assert not hasattr(hooks, "__dict__") and not hasattr(hooks, "truth")
    assert hooks.worker_status() == []  # this backend renders in-process
    with pytest.raises(MonoexploreError, match="renders in-process"):
        hooks.kill_render_worker()
    with pytest.raises(MonoexploreError, match="finite"):
        hooks.set_wind(float("nan"), 0.0)


def test_the_handle_forwards_the_protocol_and_the_truth_sees_its_effect(sim) -> None:
    t0 = sim.drone.clock.now_ns()
    msgs = sim.drone.spin(100_000_000)
    assert sim.drone.clock.now_ns() == t0 + 100_000_000
    assert any(isinstance(m, Navdata) for m in msgs)
    z0 = float(sim.truth.position[2])
    sim.drone.takeoff()
    for _ in range(40):
        sim.drone.spin(100_000_000)
    sim.drone.send(CmdVel())
    assert float(sim.truth.position[2]) > z0 + 0.5  # it flew: the truth is the same drone's


def test_capabilities_are_declared_from_the_simulated_sensors(sim) -> None:
    c = sim.capabilities
    assert isinstance(c, DroneCapabilities) and c.name == "sim" and c.simulated
    assert (c.camera_rate_hz, c.navdata_rate_hz, c.altimeter_rate_hz) == (30.0, 200.0, 25.0)
    assert c.camera_latency_s == pytest.approx(0.1) and c.navdata_has_velocity
    with pytest.raises(ConfigError, match="camera_rate_hz"):
        DroneCapabilities("x", 0.0, 0.1, 200.0, True, 25.0, 6.0, 0.0, False)


@pytest.mark.parametrize(("spec", "why"), [
    ("bebop", "unknown backend 'bebop'"), ("", "needs a backend name"),
    ("sim:192.168.1.1", "takes no host")])
def test_a_bad_backend_name_is_one_clear_error(spec: str, why: str) -> None:
    with pytest.raises(ConfigError, match=why):
        open_backend(spec, "airlab", 1)


def test_a_spec_splits_into_name_and_host() -> None:
    assert parse_drone_spec("sim") == ("sim", None)


def test_explore_refuses_an_unknown_backend_before_take_off(tmp_path, capsys) -> None:
    from monoexplore.cli import main

    out = tmp_path / "run"
    assert main(["explore", "--drone", "bebop", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown backend 'bebop'" in err and "Traceback" not in err
    assert not out.exists()


def test_sensor_topics_take_their_rates_from_the_declared_capabilities() -> None:
    """Issue 12/15: the liveness limits of /drone/* follow the backend. At the simulator's
    rates the table is exactly the one the mission always had; a Tello's 10 Hz state is not
    stale at the AR.Drone's 0.1 s (2.5 periods: 0.25 s) and its minimum rate is 5 Hz."""
    from monoexplore.backends.registry import tello_capabilities
    from monoexplore.bus import InputWatch
    from monoexplore.mission.topics import mission_registry
    from monoexplore.sim.drone import SimConfig

    s = SimConfig().sensors
    sim_caps = DroneCapabilities("sim", s.camera_rate_hz, s.camera_latency_s, s.navdata_rate_hz,
                                 True, s.altimeter_rate_hz, s.altimeter_max_range_m, 0.0, True)
    assert dict(mission_registry(sim_caps)) == dict(mission_registry())
    tello = mission_registry(tello_capabilities())
    nav = tello["/drone/navdata"]
    assert (nav.rate_hz, nav.stale_after_s, nav.min_rate_hz) == (10.0, 0.25, 5.0)
    assert tello["/drone/image"] == mission_registry()["/drone/image"]  # 30 fps both
    assert tello["/drone/altimeter"].stale_after_s == 0.25
    watch, old = InputWatch(nav), InputWatch(mission_registry()["/drone/navdata"])
    for k in range(30):  # 10 Hz for 3 s
        watch.observe(k * 100_000_000)
        old.observe(k * 100_000_000)
    at = 29 * 100_000_000 + 150_000_000  # 0.15 s after the last state
    assert watch.status(at).ok and not old.status(at).alive


class _StubDrone:
    """A Drone that never flies: the mission's wiring is what is tested."""

    clock = SimClock()
    camera = ardrone_front_camera()

    def spin(self, duration_ns):
        return []

    def send(self, cmd):
        pass


def test_a_hardware_backend_flies_its_own_control_delay_and_the_published_motion_model():
    """Issue 12: the simulator's identified filter (0 ms control delay, its fitted motion
    model) is the simulator's; on a hardware backend the filter takes the declared control
    delay and tum_ardrone's published model, unless ``fusion_from_backend`` is off."""
    import dataclasses

    from monoexplore.backends.registry import ardrone_capabilities
    from monoexplore.fusion.config import MotionModelParams
    from monoexplore.mission.config import SIM_MOTION, MissionConfig, backend_fusion_config

    base = MissionConfig().fusion
    assert base.delay.control_delay_ms == 0.0 and base.motion == SIM_MOTION
    hw = backend_fusion_config(base, ardrone_capabilities())
    assert hw.delay.control_delay_ms == pytest.approx(100.0) and hw.motion == MotionModelParams()
    assert hw.t_body_cam_m == base.t_body_cam_m and hw.noise == base.noise
    assert base.delay.stream_timeout_ms == 400.0 and hw.delay.stream_timeout_ms == 1000.0

    def delay_ms(caps, cfg=None):
        cfg = cfg or MissionConfig(inline_mapper=True)
        m = Mission(_StubDrone(), cfg, auto_start=False, capabilities=caps)
        try:
            return m.fusion.est.commands.delay_ns / 1e6
        finally:
            m.slam.close()

    assert delay_ms(ardrone_capabilities()) == pytest.approx(100.0)
    assert delay_ms(None) == 0.0  # the simulator (no capabilities, or simulated ones)
    off = dataclasses.replace(MissionConfig(inline_mapper=True), fusion_from_backend=False)
    assert delay_ms(ardrone_capabilities(), off) == 0.0  # the file's filter, as given


def test_the_camera_mount_is_the_backends_unless_the_run_config_gives_one():
    """Issue 15: the filter's camera-to-body extrinsics come from the backend (the
    simulator's own mount -- the same filter as before --, the Tello's 12 deg down, the
    AR.Drone's level camera 12 cm ahead) unless ``camera_mount.source`` is ``config``; the
    mission's config (what a run's config.yaml records) carries the mount it flew."""
    import dataclasses
    import math

    from monoexplore.backends.registry import (
        ardrone_capabilities,
        open_backend,
        tello_capabilities,
    )
    from monoexplore.mission.config import CameraMount, MissionConfig, resolve_camera_mount

    cfg = MissionConfig(inline_mapper=True)
    sim = open_backend("sim", "airlab", 1)
    try:
        on_sim = resolve_camera_mount(cfg, sim.capabilities)
    finally:
        sim.close()
    assert on_sim.fusion == cfg.fusion  # the simulator: exactly the filter it had
    assert on_sim.camera_mount == CameraMount("config", (0.12, 0.0, 0.0), 0.0)
    tello = resolve_camera_mount(cfg, tello_capabilities())
    assert tello.fusion.camera_pitch_down_rad == pytest.approx(math.radians(12.0))
    assert tello.fusion.t_body_cam_m == (0.05, 0.0, 0.0)
    ardrone = resolve_camera_mount(cfg, ardrone_capabilities())
    assert ardrone.fusion.t_body_cam_m == (0.12, 0.0, 0.0)
    assert ardrone.fusion.camera_pitch_down_rad == 0.0
    measured = dataclasses.replace(cfg, camera_mount=CameraMount("config", (0.03, 0.0, 0.01),
                                                                 0.25))
    mine = resolve_camera_mount(measured, tello_capabilities())
    assert mine.fusion.t_body_cam_m == (0.03, 0.0, 0.01)
    assert mine.fusion.camera_pitch_down_rad == 0.25
    assert resolve_camera_mount(mine, None) == mine  # idempotent
    m = Mission(_StubDrone(), cfg, auto_start=False, capabilities=tello_capabilities())
    try:
        assert m.config.camera_mount.pitch_down_rad == pytest.approx(math.radians(12.0))
        assert m.fusion.est.cfg.camera_pitch_down_rad == pytest.approx(math.radians(12.0))
    finally:
        m.slam.close()
    with pytest.raises(ConfigError, match=r"camera_mount\.source"):
        CameraMount("measured")
    with pytest.raises(ConfigError, match=r"camera_mount\.pitch_down_rad"):
        CameraMount("config", (0.0, 0.0, 0.0), math.nan)


def test_the_disturbance_compensation_needs_tilt_set_point_sticks():
    """Issue 14: the observer's compensation is a tilt command, so it takes the backend's
    tilt per unit command (the simulator's and the AR.Drone's 12 deg) and is off for a
    Tello, whose sticks fly its own velocity loop; a config that turned it off stays off."""
    import dataclasses
    import math

    from monoexplore.backends.registry import (
        ardrone_capabilities,
        open_backend,
        tello_capabilities,
    )
    from monoexplore.control.disturbance import DisturbanceConfig
    from monoexplore.mission.config import MissionConfig, disturbance_config

    base = DisturbanceConfig()
    sim = open_backend("sim", "airlab", 1)
    try:
        assert disturbance_config(base, sim.capabilities) == base  # the same observer
    finally:
        sim.close()
    assert disturbance_config(base, ardrone_capabilities()).max_tilt_rad == pytest.approx(
        math.radians(12.0))
    assert not disturbance_config(base, tello_capabilities()).enabled
    off = dataclasses.replace(base, enabled=False)
    assert not disturbance_config(off, ardrone_capabilities()).enabled
    assert disturbance_config(base, None) == base
    m = Mission(_StubDrone(), MissionConfig(inline_mapper=True), auto_start=False,
                capabilities=tello_capabilities())
    try:
        assert m.control.disturbance is None
    finally:
        m.slam.close()


def test_on_a_wall_clock_the_loop_never_waits_for_the_mapper():
    """Issue 15: the SLAM node's wait for a lagging mapper is the lockstep simulator's (its
    clock stops meanwhile); on a hardware backend it stopped the control loop for 2.6 s after
    a map reset (Tello emulator, navdata stale, landed). Hardware: no wait; sim: the bound."""
    from monoexplore.backends.registry import ardrone_capabilities, tello_capabilities
    from monoexplore.mission.config import MissionConfig

    def lag(caps):
        m = Mission(_StubDrone(), MissionConfig(inline_mapper=True), auto_start=False,
                    capabilities=caps)
        try:
            return m.slam_node.max_lag_ns
        finally:
            m.slam.close()

    assert lag(tello_capabilities()) is None and lag(ardrone_capabilities()) is None
    assert lag(None) == MissionConfig().mission.max_mapping_lag_ms * 1_000_000


def test_ports_and_camera_flags_reach_a_hardware_backend_and_are_refused_for_the_sim(tmp_path):
    """Issue 15 item 4: `--camera FILE` overrides a backend's default calibration on every
    flying command (explore, station, drone check); `--ports` sets its ports."""
    from monoexplore.backends.tello.protocol import TelloPorts
    from monoexplore.cli import _backend_options, build_parser
    from monoexplore.errors import ConfigError
    from monoexplore.geometry.camera import tello_camera

    cam = tello_camera()
    cam.save_yaml(tmp_path / "camera.yaml")
    for command in ("explore", "station", "drone"):
        argv = ([command, "check"] if command == "drone" else [command]) + [
            "--drone", "tello:127.0.0.1", "--camera", str(tmp_path / "camera.yaml"),
            "--ports", "18889,18890,21111"]
        opts = _backend_options(build_parser().parse_args(argv))
        got = opts["camera"]
        assert (got.width, got.height, got.fx, got.cx, got.k1) == (
            cam.width, cam.height, cam.fx, cam.cx, cam.k1)
        assert opts["tello_config"].ports == TelloPorts(18889, 18890, 21111)
    with pytest.raises(ConfigError, match="hardware --drone"):
        _backend_options(build_parser().parse_args(
            ["explore", "--camera", str(tmp_path / "camera.yaml")]))
