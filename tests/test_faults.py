"""(issue 14) Fault injection around a Drone: each fault does what its table row says, only
while it is active, reproducibly, and announces its start and end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monoexplore.clock import SimClock
from monoexplore.config import from_mapping
from monoexplore.drone.faults import FaultKind, FaultSpec, FaultyDrone
from monoexplore.errors import ConfigError
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Image, Navdata

MS = 1_000_000
K = FaultKind


class _Fake:
    """A drone that delivers a 25 fps grey frame, 200 Hz navdata and a 25 Hz altimeter."""

    def __init__(self) -> None:
        self.clock = SimClock()
        self.camera = None
        self.sent: list[CmdVel] = []
        self.took_off = False

    def takeoff(self) -> None:
        self.took_off = True

    def land(self) -> None: ...

    def emergency(self) -> None: ...

    def send(self, cmd: CmdVel) -> None:
        self.sent.append(cmd)

    def spin(self, duration_ns: int) -> list:
        out = []
        t0 = self.clock.now_ns()
        for t in range(t0 + 5 * MS, t0 + duration_ns + 1, 5 * MS):
            self.clock.set_ns(t)
            out.append(Navdata(Header(0, t, "base_link"), 0.01, 0.02, 0.5, 0.3, 0.0, 0.0, 1.2,
                               80.0, FlightState.FLYING))
            if t % (40 * MS) == 0:
                out.append(Image(Header(0, t, "camera"), np.full((36, 64), 100, np.uint8)))
                out.append(Altimeter(Header(0, t, "sonar"), 1.2))
        return out


def _fly(faults: tuple[FaultSpec, ...], seconds: float, seed: int = 3):
    d = FaultyDrone(_Fake(), faults, seed)
    d.takeoff()
    msgs = []
    for _ in range(int(seconds / 0.02)):
        msgs += d.spin(20 * MS)
    return d, msgs


def _of(msgs, cls, t0_s: float, t1_s: float) -> list:
    return [m for m in msgs if isinstance(m, cls) and t0_s <= m.header.stamp_ns * 1e-9 < t1_s]


def test_no_fault_changes_nothing():
    _, msgs = _fly((), 2.0)
    imgs = _of(msgs, Image, 0, 9)
    assert len(imgs) == 50 and all(int(i.data[0, 0]) == 100 for i in imgs)
    assert len(_of(msgs, Navdata, 0, 9)) == 400 and len(_of(msgs, Altimeter, 0, 9)) == 50


@pytest.mark.parametrize("kind", [K.CAMERA_BLACKOUT, K.VIDEO_STALL])
def test_camera_blackout_and_stall_only_while_active(kind):
    _, msgs = _fly((FaultSpec(kind, at_s=1.0, duration_s=0.3),), 2.0)
    during, after = _of(msgs, Image, 1.0, 1.3), _of(msgs, Image, 1.3, 2.0)
    if kind is K.CAMERA_BLACKOUT:
        assert len(during) == 8 and all(int(i.data.max()) == 0 for i in during)  # 1.00-1.28 s
    else:
        assert during == []
    assert len(_of(msgs, Image, 0.0, 1.0)) == 24 and all(int(i.data[0, 0]) == 100
                                                          for i in after)


def test_frame_drops_at_their_rate_and_reproducibly():
    spec = (FaultSpec(K.FRAME_DROP, at_s=0.0, duration_s=100.0, strength=0.3),)
    _, a = _fly(spec, 40.0)
    _, b = _fly(spec, 40.0)
    kept = len(_of(a, Image, 0, 99))
    assert kept == len(_of(b, Image, 0, 99))  # the same seed, the same drops
    assert 1000 * 0.7 - 60 <= kept <= 1000 * 0.7 + 60  # 1000 frames, 30 % dropped (~4 sigma)


def test_jitter_delays_frames_but_keeps_their_order_and_stamps():
    d = FaultyDrone(_Fake(), (FaultSpec(K.FRAME_JITTER, 0.0, 10.0, 0.3),), 1)
    d.takeoff()
    arrivals = []
    for _ in range(100):
        for m in d.spin(20 * MS):
            if isinstance(m, Image):
                arrivals.append((d.clock.now_ns(), m.header.stamp_ns))
    stamps = [s for _, s in arrivals]
    assert stamps == sorted(stamps) and len(stamps) >= 40
    lags = np.array([(a - s) * 1e-9 for a, s in arrivals])
    assert lags.max() <= 0.3 + 0.04 and lags.mean() > 0.05


def test_exposure_jump_ramp_and_blur():
    _, msgs = _fly((FaultSpec(K.EXPOSURE_JUMP, 0.5, 0.5, 1.8),
                    FaultSpec(K.LIGHTING_RAMP, 1.0, 1.0, 0.5)), 2.5)
    assert {int(i.data[0, 0]) for i in _of(msgs, Image, 0.5, 1.0)} == {180}
    ramp = [int(i.data[0, 0]) for i in _of(msgs, Image, 1.0, 2.0)]
    assert ramp == sorted(ramp, reverse=True) and ramp[0] > 95 and 50 <= ramp[-1] <= 55
    assert {int(i.data[0, 0]) for i in _of(msgs, Image, 2.0, 2.5)} == {50}  # holds after
    frame = np.zeros((36, 64), np.uint8)
    frame[:, 32] = 255

    class _Edge(_Fake):
        def spin(self, duration_ns):
            return [Image(m.header, frame.copy()) if isinstance(m, Image) else m
                    for m in super().spin(duration_ns)]

    d = FaultyDrone(_Edge(), (FaultSpec(K.MOTION_BLUR, 0.0, 5.0, 9.0),), 0)
    d.takeoff()
    img = next(m for m in d.spin(100 * MS) if isinstance(m, Image))
    row = img.data[10].astype(int)
    assert row[32] < 255 and (row > 0).sum() == 9  # smeared over 9 px along the row
    assert (img.data[:, 32] == row[32]).all()  # not across rows


@pytest.mark.parametrize(("strength", "check"), [
    (0.0, lambda i: i.data.max() == 0),
    (1.0, lambda i: i.data.std() > 40),
    (2.0, lambda i: i.data.shape == (18, 32)),
])
def test_one_garbage_frame(strength, check):
    _, msgs = _fly((FaultSpec(K.GARBAGE_FRAME, 1.0, 1.0, strength),), 2.0)
    imgs = _of(msgs, Image, 1.0, 2.0)
    assert check(imgs[0]) and all(int(i.data[0, 0]) == 100 and i.data.shape == (36, 64)
                                  for i in imgs[1:])


def test_navdata_faults():
    _, msgs = _fly((FaultSpec(K.NAVDATA_NAN, 0.5, 0.5, 1.0),
                    FaultSpec(K.NAVDATA_DROPOUT, 1.0, 1.0),
                    FaultSpec(K.NAVDATA_SPIKE, 2.0, 5.0, 3.0),
                    FaultSpec(K.BATTERY_SAG, 2.0, 1.0, 12.0)), 7.0)
    assert all(math.isnan(n.vx_mps) and math.isnan(n.yaw_rad)
               for n in _of(msgs, Navdata, 0.5, 1.0))
    assert _of(msgs, Navdata, 1.0, 2.0) == []
    spiked = [n for n in _of(msgs, Navdata, 2.0, 7.0) if n.vx_mps > 1.0]
    assert 1000 * 0.05 - 30 <= len(spiked) <= 1000 * 0.05 + 30
    assert all(n.vx_mps == pytest.approx(3.3) for n in spiked)
    assert {n.battery_pct for n in _of(msgs, Navdata, 2.0, 3.0)} == {12.0}
    assert {n.battery_pct for n in _of(msgs, Navdata, 3.0, 7.0)} == {80.0}


def test_altimeter_faults():
    _, msgs = _fly((FaultSpec(K.ALTIMETER_DROPOUT, 0.5, 0.5),
                    FaultSpec(K.ALTIMETER_OFFSET, 1.0, 1.0, 0.75)), 3.0)
    assert all(math.isnan(a.range_m) for a in _of(msgs, Altimeter, 0.5, 1.0))
    assert {round(a.range_m, 3) for a in _of(msgs, Altimeter, 1.0, 2.0)} == {0.45}
    assert {round(n.altitude_m, 3) for n in _of(msgs, Navdata, 1.0, 2.0)} == {0.45}
    assert {a.range_m for a in _of(msgs, Altimeter, 2.0, 3.0)} == {1.2}


def test_command_loss_drops_commands_only_while_active():
    d = FaultyDrone(_Fake(), (FaultSpec(K.COMMAND_LOSS, 1.0, 1.0),), 0)
    d.takeoff()
    for _ in range(150):  # 3 s, a command every 20 ms
        d.send(CmdVel(linear_x=0.1))
        d.spin(20 * MS)
    assert d.dropped_commands == 50 and len(d._t.sent) == 100


def test_transitions_announce_every_start_and_end_once():
    d = FaultyDrone(_Fake(), (FaultSpec(K.VIDEO_STALL, 0.5, 0.3),
                              FaultSpec(K.GARBAGE_FRAME, 1.0, 0.01, 1.0)), 0)
    d.takeoff()
    seen = []
    for _ in range(100):
        d.spin(20 * MS)
        seen += [(round(tr.stamp_ns * 1e-9, 2), tr.spec.kind.value, tr.started)
                 for tr in d.transitions()]
    assert seen == [(0.5, "video_stall", True), (0.8, "video_stall", False),
                    (1.0, "garbage_frame", True), (1.02, "garbage_frame", False)]


def test_before_take_off_nothing_is_injected():
    d = FaultyDrone(_Fake(), (FaultSpec(K.VIDEO_STALL, 0.0, 100.0),), 0)
    assert any(isinstance(m, Image) for m in d.spin(200 * MS))
    d.takeoff()
    assert not any(isinstance(m, Image) for m in d.spin(200 * MS))


def test_specs_are_validated_and_load_from_config_data():
    spec = from_mapping(FaultSpec, {"kind": "frame_drop", "at_s": 3, "strength": 0.1})
    assert spec == FaultSpec(K.FRAME_DROP, 3.0, 1.0, 0.1)
    with pytest.raises(ConfigError, match="not one of"):
        from_mapping(FaultSpec, {"kind": "gremlins", "at_s": 1})
    with pytest.raises(ConfigError, match=r"frame_drop\.strength"):
        FaultSpec(K.FRAME_DROP, 1.0, 1.0, 1.5)
    with pytest.raises(ConfigError, match=r"duration_s"):
        FaultSpec(K.VIDEO_STALL, 1.0, 0.0)
    with pytest.raises(ConfigError, match=r"at_s"):
        FaultSpec(K.VIDEO_STALL, float("nan"))


def test_the_drone_node_injects_and_publishes_each_start_and_end():
    from monoexplore.bus import Bus
    from monoexplore.mission.config import FaultConfig
    from monoexplore.mission.nodes import DRONE_COMMAND, FAULT, DroneNode, event
    from monoexplore.mission.topics import mission_registry

    fake = _Fake()
    bus = Bus(fake.clock, mission_registry())
    spec = FaultSpec(K.COMMAND_LOSS, 0.2, 0.2)
    node = DroneNode(bus, fake, FaultConfig(inject=(spec, FaultSpec(K.VIDEO_STALL, 0.2, 0.2))))
    seen, frames = [], []
    bus.subscribe("/events", lambda e: seen.append(e) if e.name == FAULT else None)
    bus.subscribe("/drone/image", frames.append)
    bus.publish("/events", event(bus, DRONE_COMMAND, {"action": "takeoff"}))
    assert fake.took_off
    for _ in range(30):
        bus.publish("/cmd_vel", CmdVel(linear_x=0.1))
        node.step(20 * MS)
    assert [(e.detail["fault"], e.detail["started"]) for e in seen] == [
        ("command_loss", True), ("video_stall", True), ("command_loss", False),
        ("video_stall", False)]
    assert seen[0].detail == {**spec.describe(), "started": True}
    assert len(fake.sent) == 20  # 10 of 30 commands lost
    assert not any(0.2 <= f.header.stamp_ns * 1e-9 < 0.4 for f in frames) and frames


def test_without_faults_the_drone_node_is_the_drone_itself():
    from monoexplore.bus import Bus
    from monoexplore.mission.nodes import DroneNode
    from monoexplore.mission.topics import mission_registry

    fake = _Fake()
    node = DroneNode(Bus(fake.clock, mission_registry()), fake)
    assert node.drone is fake and node.injector is None


def test_the_report_names_the_faults_and_checks_them():
    from monoexplore.eval.report import ReportError, RunReport

    base = dict(room="r", seed=1, strategy="dynamic", outcome="time_limit",
                flight_time_s=10.0, wall_time_s=5.0, realtime_factor=2.0, coverage=0.5,
                coverage_curve=((10.0, 0.5),), free_precision=1.0, occupied_precision=None,
                occupied_recall=None, collisions=0, min_clearance_m=1.0, path_length_m=3.0,
                tracking_losses=0, recoveries=0, ate_rmse_m=0.1, scale_error=None,
                slam_track_ms_p50=None, planner_ms_p50=None, keyframes=2, map_points=10)
    spec = FaultSpec(K.FRAME_DROP, 3.0, 5.0, 0.3).describe()
    r = RunReport(**base, faults=(spec,))
    assert RunReport.from_dict(r.to_dict()) == r and r.to_dict()["faults"] == [spec]
    assert RunReport(**base).to_dict()["faults"] is None  # an old report: no key value
    with pytest.raises(ReportError, match=r"faults\[0\]"):
        RunReport(**base, faults=({"fault": "x", "at_s": 1.0},))
    with pytest.raises(ReportError, match=r"faults\[0\]\.strength"):
        RunReport(**base, faults=({**spec, "strength": float("nan")},))
    # the workers' fates
    ba = {"worker": "bundle_adjustment", "deaths": 1, "restarts": 1, "in_process": False}
    cam = {"worker": "render", "deaths": 3, "restarts": 2, "camera_dead": True}
    r = RunReport(**base, workers=(ba, cam))
    assert RunReport.from_dict(r.to_dict()) == r and r.to_dict()["workers"] == [ba, cam]
    assert RunReport(**base).to_dict()["workers"] is None
    with pytest.raises(ReportError, match=r"workers\[0\]\.deaths"):
        RunReport(**base, workers=({**ba, "deaths": -1},))
    with pytest.raises(ReportError, match=r"workers\[1\]\.camera_dead"):
        RunReport(**base, workers=(ba, {**cam, "camera_dead": "yes"}))
    with pytest.raises(ReportError, match=r"workers\[0\]"):
        RunReport(**base, workers=({"worker": "render"},))


class _Windy(_Fake):
    """A fake that can be blown on, recording every wind it was given."""

    def __init__(self) -> None:
        super().__init__()
        self.winds: list[tuple[float, float, float]] = []  # (flight s, ax, ay)

    def set_wind(self, ax: float, ay: float) -> None:
        self.winds.append((self.clock.now_ns() * 1e-9, ax, ay))


def test_a_gust_blows_with_its_strength_only_while_active_and_reproducibly():
    spec = FaultSpec(K.WIND_GUST, at_s=1.0, duration_s=0.5, strength=2.5)
    runs = []
    for _ in range(2):
        d = FaultyDrone(_Windy(), (spec,), seed=4)
        d.takeoff()
        for _ in range(100):  # 2 s
            d.spin(20 * MS)
        runs.append(d._t.winds)
    on, off = runs[0]
    assert on[0] == pytest.approx(1.0, abs=0.021)  # from the spin at 1.0 s ...
    assert math.hypot(on[1], on[2]) == pytest.approx(2.5)
    assert off[0] == pytest.approx(1.5, abs=0.021) and off[1:] == (0.0, 0.0)  # ... to 1.5 s
    assert len(runs[0]) == 2 and runs[0] == runs[1]  # set on change only; same seed, same


def test_a_wind_fault_needs_a_drone_that_can_be_blown_on():
    with pytest.raises(ConfigError, match="wind_drift acts on the vehicle"):
        FaultyDrone(_Fake(), (FaultSpec(K.WIND_DRIFT, at_s=0.0, duration_s=9.0,
                                        strength=0.5),), 0)


def test_the_simulated_wind_pushes_the_hovering_hull_downwind():
    """The simulator's dynamics: 2.5 m/s^2 along +y for 1.5 s moves a hovering drone by
    decimetres along +y (its own hover brakes it through the optical flow afterwards); the
    same flight without wind stays within centimetres."""
    from monoexplore.sim.dynamics import DynamicsConfig, QuadrotorDynamics
    from monoexplore.sim.flight_states import FlightEvent

    def fly(wind: tuple[float, float]) -> tuple[float, float]:
        dyn = QuadrotorDynamics(DynamicsConfig(disturbance_accel_mps2=0.0), None,
                                (0.0, 0.0, 1.0), 0.0, 0)
        dyn.request(FlightEvent.TAKEOFF)
        dyn.flight_state, dyn.resting = FlightState.HOVERING, False
        n = round(1.5 / dyn.config.physics_dt_s)
        dyn.wind_accel = wind
        for _ in range(n):
            dyn.step(CmdVel(), 1.0, None)
        return dyn.state.x, dyn.state.y

    x0, y0 = fly((0.0, 0.0))
    x1, y1 = fly((0.0, 2.5))
    assert math.hypot(x0, y0) < 0.01
    assert y1 > 0.2 and abs(x1) < 0.05
