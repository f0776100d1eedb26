"""Sensor rates, latencies, noise, yaw drift, altimeter over a desk, optical flow (sim.sensors)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.clock import s_to_ns
from monoexplore.errors import ConfigError, SensorError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.geometry.transforms import camera_pose_world, rpy_to_matrix
from monoexplore.messages import Altimeter, FlightState, Image, Navdata
from monoexplore.sim.fake_scene import ConstantRenderer, FakeBox, FakeScene
from monoexplore.sim.sensors import SensorConfig, SensorSuite, world_to_body
from monoexplore.sim.vehicle import VehicleState

DT_NS = 5_000_000
DESK = FakeBox(1.0, 2.0, -0.5, 0.5, 0.75)
CAM = ardrone_front_camera()


def suite(cfg: SensorConfig | None = None, scene=None, renderer=None, seed: int = 0):
    return SensorSuite(cfg or SensorConfig(), scene or FakeScene(boxes=(DESK,)), renderer, CAM,
                       DT_NS / 1e9, seed)  # fmt: skip


def record(sensors: SensorSuite, s: VehicleState, seconds: float, move=None):
    """Tick at 200 Hz like SimDrone; returns [(arrival_tick_ns, msg)] and the true states."""
    out, states = [], {}
    for k in range(1, round(seconds * 200) + 1):
        now = k * DT_NS
        if move is not None:
            move(s, now)
        sensors.flow.step(*s.body_velocity(), plain=sensors.floor_plain)
        sensors.capture(now, s, FlightState.HOVERING, 80.0)
        states[now] = dataclasses.replace(s)
        out += [(now, m) for m in sensors.deliver(now)]
    return out, states


def of_type(msgs, cls):
    return [m for _, m in msgs if isinstance(m, cls)]


def hover_state(**kw) -> VehicleState:
    return VehicleState(**{"x": 0.0, "y": 0.0, "z": 1.0, **kw})


# --- rates and latencies -----------------------------------------------------------------------


def test_rates_stamps_and_latencies():
    cfg = SensorConfig()
    msgs, _ = record(suite(renderer=ConstantRenderer(CAM)), hover_state(), 10.0)
    latency = {
        Image: s_to_ns(cfg.camera_latency_s),
        Navdata: s_to_ns(cfg.navdata_latency_s),
        Altimeter: s_to_ns(cfg.altimeter_latency_s),
    }
    for cls, rate in ((Image, 30), (Navdata, 200), (Altimeter, 25)):
        ms = [(t, m) for t, m in msgs if isinstance(m, cls)]
        stamps = np.array([m.header.stamp_ns for _, m in ms])
        # every slot k / rate up to 10 s - latency is captured once, at the first tick after it
        assert len(ms) == pytest.approx(rate * (10.0 - latency[cls] / 1e9), abs=1.5)
        assert np.all(stamps % DT_NS == 0)
        assert np.mean(np.diff(stamps)) == pytest.approx(1e9 / rate, rel=0.01)
        assert [m.header.seq for _, m in ms] == list(range(len(ms)))
        for arrived, m in ms:  # delivered at the first tick at or after stamp + latency
            assert 0 <= arrived - (m.header.stamp_ns + latency[cls]) < DT_NS
    assert [t for t, _ in msgs] == sorted(t for t, _ in msgs)


def test_camera_renders_the_true_camera_pose_at_capture_time():
    r = ConstantRenderer(CAM)
    sensors = suite(renderer=r)

    def move(s, now):
        s.x, s.yaw, s.pitch = now * 1e-9, 0.3 * now * 1e-9, 0.05

    msgs, states = record(sensors, hover_state(), 1.0, move)
    images = of_type(msgs, Image)
    assert len(r.poses) >= len(images) > 20
    for img, pose in zip(images, r.poses, strict=False):
        s = states[img.header.stamp_ns]
        off = np.array(SensorConfig().camera_offset_body_m)
        expected = camera_pose_world(np.array([s.x, s.y, s.z]), s.roll, s.pitch, s.yaw, off)
        np.testing.assert_allclose(pose, expected, atol=1e-12)
        assert img.header.frame_id == "camera" and img.data.shape == (360, 640, 3)
    # the camera sits ahead of the body centre, along the body x axis
    s = states[images[0].header.stamp_ns]
    ahead = r.poses[0][:3, 3] - np.array([s.x, s.y, s.z])
    assert ahead @ rpy_to_matrix(s.roll, s.pitch, s.yaw)[:, 0] == pytest.approx(0.12)


def test_frame_drops_leave_sequence_gaps():
    sensors = suite(SensorConfig(camera_drop_prob=0.5), renderer=ConstantRenderer(CAM))
    images = of_type(record(sensors, hover_state(), 10.0)[0], Image)
    assert 100 < len(images) < 200  # ~150 of ~300 (binomial sd 8.7)
    assert images[-1].header.seq > len(images)


def test_renderer_with_the_wrong_image_size_is_a_sensor_error():
    class Tiny:
        def render(self, T):
            return np.zeros((10, 10, 3), np.uint8)

    with pytest.raises(SensorError, match="expected uint8 \\(360, 640, 3\\)"):
        record(suite(renderer=Tiny()), hover_state(), 0.1)


# --- noise statistics --------------------------------------------------------------------------


def test_attitude_and_altimeter_noise_near_configured_sigma():
    cfg = SensorConfig()
    msgs, _ = record(suite(cfg), hover_state(roll=0.1, pitch=-0.05), 20.0)
    nav = of_type(msgs, Navdata)
    roll = np.array([m.roll_rad for m in nav])
    pitch = np.array([m.pitch_rad for m in nav])
    # N = 4000: the sample std is within ~1.1 % (1 sd) of sigma; the mean within sigma/63 + bias
    assert np.std(roll) == pytest.approx(cfg.attitude_noise_rad, rel=0.05)
    assert np.std(pitch) == pytest.approx(cfg.attitude_noise_rad, rel=0.05)
    assert abs(np.mean(roll) - 0.1) < 4 * cfg.attitude_bias_rad
    alt = np.array([m.range_m for m in of_type(msgs, Altimeter)])
    assert np.std(alt) == pytest.approx(cfg.altimeter_noise_m, rel=0.15)  # N = 500
    assert np.mean(alt) == pytest.approx(1.0, abs=0.003)
    assert all(m.altitude_m in alt for m in nav[-10:])  # navdata repeats the ultrasound


def test_imu_reads_gravity_at_rest_and_the_yaw_rate():
    cfg = SensorConfig()
    msgs, _ = record(suite(cfg), hover_state(yaw_rate=0.5), 5.0)
    nav = of_type(msgs, Navdata)
    acc = np.array([m.accel_mps2 for m in nav])
    gyro = np.array([m.gyro_radps for m in nav])
    np.testing.assert_allclose(acc.mean(axis=0), [0, 0, 9.81], atol=5 * cfg.accel_bias_mps2)
    np.testing.assert_allclose(gyro.mean(axis=0), [0, 0, 0.5], atol=5 * cfg.gyro_bias_radps)
    assert np.std(acc[:, 0]) == pytest.approx(cfg.accel_noise_mps2, rel=0.1)


@given(
    st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-4, 4),
    st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),
)  # fmt: skip
def test_world_to_body_is_the_transposed_rotation(roll, pitch, yaw, v):
    expected = rpy_to_matrix(roll, pitch, yaw).T @ np.array(v)
    np.testing.assert_allclose(world_to_body(v, roll, pitch, yaw), expected, atol=1e-9)


def test_yaw_drifts_slowly_as_a_random_walk():
    cfg = SensorConfig()
    biases, jumps = [], []
    for seed in range(24):
        msgs, _ = record(suite(cfg, seed=seed), hover_state(yaw=1.0), 10.0)
        err = np.array([m.yaw_rad - 1.0 for m in of_type(msgs, Navdata)])
        biases.append(err[-20:].mean())
        jumps.append(np.abs(np.diff(err)).max())
    # random walk: std after T = 10 s is sigma_rw sqrt(T) (24 runs: +-15 % at 1 sd)
    assert np.std(biases) == pytest.approx(cfg.yaw_drift_rad_per_sqrt_s * math.sqrt(10), rel=0.4)
    walk_per_sample = cfg.yaw_drift_rad_per_sqrt_s * math.sqrt(1 / cfg.navdata_rate_hz)
    step_sd = math.hypot(math.sqrt(2) * cfg.yaw_noise_rad, walk_per_sample)
    assert max(jumps) < 6 * step_sd  # never jumps: 48,000 sample-to-sample steps within 6 sd


# --- altimeter ---------------------------------------------------------------------------------


def test_altimeter_reads_the_desk_top_and_jumps_at_its_edge():
    def move(s, now):
        s.x = 0.5 + 1.0 * now * 1e-9  # 1 m/s across the desk edge at x = 1.0

    msgs, states = record(suite(), hover_state(z=1.2), 1.0, move)
    alt = of_type(msgs, Altimeter)
    xs = np.array([states[m.header.stamp_ns].x for m in alt])
    r = np.array([m.range_m for m in alt])
    np.testing.assert_allclose(r[xs < 1.0], 1.2, atol=0.05)
    np.testing.assert_allclose(r[xs > 1.0], 1.2 - 0.75, atol=0.05)
    k = int(np.argmax(xs > 1.0))
    assert r[k - 1] - r[k] == pytest.approx(0.75, abs=0.06)  # one sample, 0.75 m jump


def test_altimeter_is_nan_out_of_range():
    cfg = SensorConfig(altimeter_max_range_m=2.0)
    msgs, _ = record(suite(cfg), hover_state(z=2.5), 0.5)
    assert all(math.isnan(m.range_m) for m in of_type(msgs, Altimeter))


# --- bottom optical flow -----------------------------------------------------------------------


def flow_errors(x: float, seed: int = 0):
    scene = FakeScene(plain_below_x=0.0)
    msgs, _ = record(suite(scene=scene, seed=seed), hover_state(x=x, vx=0.4), 10.0)
    nav = of_type(msgs, Navdata)[10:]
    return np.array([m.vx_mps - 0.4 for m in nav]), np.array([m.vx_mps == 0.0 for m in nav])


def test_flow_noise_is_worse_over_a_plain_floor_with_dropouts():
    cfg = SensorConfig()
    err_tex, drop_tex = flow_errors(1.0)
    err_plain, drop_plain = flow_errors(-1.0)
    assert not drop_tex.any()
    assert drop_plain.mean() == pytest.approx(cfg.flow_dropout_prob_plain, abs=0.015)
    white_tex = np.std(np.diff(err_tex)) / math.sqrt(2)  # differencing removes the slow bias
    white_plain = np.std(np.diff(err_plain[~drop_plain])) / math.sqrt(2)
    assert white_tex == pytest.approx(cfg.flow_noise_mps, rel=0.1)
    assert white_plain / white_tex == pytest.approx(cfg.flow_plain_factor, rel=0.15)


def test_flow_reports_body_frame_velocity():
    msgs, _ = record(suite(), hover_state(yaw=math.pi / 2, vx=0.0, vy=0.5), 2.0)
    nav = of_type(msgs, Navdata)
    assert np.mean([m.vx_mps for m in nav]) == pytest.approx(0.5, abs=0.05)  # forward
    assert np.mean([m.vy_mps for m in nav]) == pytest.approx(0.0, abs=0.05)


# --- determinism and configuration -------------------------------------------------------------


def stream(seed: int):
    msgs, _ = record(suite(seed=seed), hover_state(vx=0.2), 2.0)
    return [(type(m).__name__, m.header.seq, m.header.stamp_ns, getattr(m, "roll_rad", None),
             getattr(m, "vx_mps", None), getattr(m, "range_m", None)) for _, m in msgs]  # fmt: skip


def test_same_seed_same_stream_other_seed_other_noise():
    a, b, c = stream(7), stream(7), stream(8)
    assert a == b
    assert a != c
    assert [x[:3] for x in a] == [x[:3] for x in c]  # timing does not depend on the seed


def test_sensor_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="camera_rate_hz"):
        SensorConfig(camera_rate_hz=0.0)
    with pytest.raises(ConfigError, match="camera_drop_prob"):
        SensorConfig(camera_drop_prob=1.5)
    with pytest.raises(ConfigError, match="altimeter_noise_m"):
        SensorConfig(altimeter_noise_m=-0.01)
    with pytest.raises(ConfigError, match="navdata_latency_s"):
        SensorConfig(navdata_latency_s=math.nan)
