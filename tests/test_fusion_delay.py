"""Delay compensation: queues, the safe horizon, in-order fusion of late packets, prediction to
now + control delay, and rejection of NaN / out-of-order packets."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from _synth_drone import MS, SynthConfig, SynthDrone, stamp_of
from monoexplore.fusion import FusionConfig, StateEstimator, TrackingQuality
from monoexplore.fusion.delay import CommandHistory, MeasurementQueue, Stream, StreamClock
from monoexplore.fusion.delay import safe_horizon as horizon
from monoexplore.fusion.types import SlamObservation
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Navdata


def test_command_history_applies_the_control_delay() -> None:
    h = CommandHistory(100 * MS)
    assert np.all(h.at(0) == 0)
    h.add(1000 * MS, np.array([0.5, 0, 0, 0]))
    h.add(1200 * MS, np.array([0, 0.5, 0, 0]))
    assert np.all(h.at(1099 * MS) == 0)
    assert h.at(1100 * MS)[0] == 0.5 and h.at(1299 * MS)[0] == 0.5
    assert h.at(1300 * MS)[1] == 0.5
    assert h.next_change_after(1150 * MS) == 1300 * MS and h.next_change_after(1300 * MS) is None
    h.prune_before(1350 * MS)
    assert len(h) == 1 and h.at(1400 * MS)[1] == 0.5
    with pytest.raises(ValueError):
        h.add(900 * MS, np.zeros(4))


def test_queue_orders_by_capture_time_then_stream() -> None:
    q = MeasurementQueue()
    q.push(30, Stream.SLAM, "s")
    q.push(10, Stream.ALTIMETER, "a")
    q.push(30, Stream.NAVDATA, "n")
    q.push(20, Stream.NAVDATA, "m")
    assert [i.payload for i in q.pop_until(30)] == ["a", "m", "n", "s"]
    assert len(q) == 0


def test_horizon_waits_for_live_streams_only() -> None:
    c = StreamClock()
    c.mark(Stream.NAVDATA, 1000 * MS)
    c.mark(Stream.SLAM, 900 * MS)
    assert horizon(c, 400 * MS, 1000 * MS) == 900 * MS
    c.mark(Stream.NAVDATA, 1500 * MS)  # the camera has been silent for 600 ms
    assert horizon(c, 400 * MS, 1000 * MS) == 1500 * MS
    c.mark(Stream.SLAM, 1490 * MS)
    assert horizon(c, 400 * MS, 50 * MS) == 1490 * MS
    assert horizon(c, 400 * MS, 5 * MS) == 1495 * MS  # never more than max lag behind


def _flight(seed: int = 3) -> tuple[SynthDrone, list[tuple[int, object]]]:
    """7 s with a climb and a forward move; camera LOST for the first 0.5 s."""
    sc = SynthConfig(seed=seed, vision=lambda t: (TrackingQuality.GOOD if t > 0.5
                                                  else TrackingQuality.LOST))
    d = SynthDrone(sc)
    out: list[tuple[int, object]] = []
    for k in range(350):
        cmd = CmdVel(linear_z=0.4 if 50 <= k < 100 else 0.0,
                     linear_x=0.2 if 200 <= k < 250 else 0.0)
        d.send(cmd)
        out.append((d.t_ns, (cmd, d.t_ns)))
        out += d.spin(20 * MS)
    return d, out


def _feed(est: StateEstimator, items) -> None:
    for _, m in items:
        if isinstance(m, tuple):
            est.on_cmd(*m)
        elif isinstance(m, Navdata):
            est.on_navdata(m)
        elif isinstance(m, Altimeter):
            est.on_altimeter(m)
        else:
            est.on_slam(m)


def test_late_packets_fused_in_order_equal_on_time_packets() -> None:
    """Same measurements, once as they arrive (navdata 10 ms, video 75 ms late) and once in
    capture order as if on time: after the end of the stream both filters are identical."""
    _, arrived = _flight()
    on_time = sorted(arrived, key=lambda am: (am[1][1] if isinstance(am[1], tuple)
                                              else stamp_of(am[1])))
    late, timely = StateEstimator(), StateEstimator()
    _feed(late, arrived)
    _feed(timely, on_time)
    late.flush()
    timely.flush()
    assert late.rejected.total() == 0 and timely.rejected.total() == 0
    assert late.committed.t_ns == timely.committed.t_ns
    assert np.allclose(late.committed.x, timely.committed.x, atol=1e-12)
    assert np.allclose(late.committed.P, timely.committed.P, atol=1e-12)
    assert late.slam_to_map is not None
    assert np.allclose(late.slam_to_map.t, timely.slam_to_map.t, atol=1e-12)


def test_prediction_reaches_where_the_drone_will_be_when_a_command_acts() -> None:
    """During a manoeuvre, the predicted state (now + control delay) is much closer to the truth
    at that time than the newest filtered state is."""
    from monoexplore.fusion.config import ProcessNoise

    calm = ProcessNoise(accel_xy_mps2=0.01, accel_z_mps2=0.01, attitude_rate_radps=0.001,
                        yaw_accel_radps2=0.01)  # nearly deterministic: the future is knowable
    d = SynthDrone(SynthConfig(seed=4, process=calm))
    est = StateEstimator(FusionConfig())
    predicted, newest = [], []  # (estimated vx, time it is an estimate for)
    for k in range(300):
        cmd = CmdVel(linear_x=0.3 if (k // 50) % 2 else -0.3)
        d.send(cmd)
        est.on_cmd(cmd, d.t_ns)
        _feed(est, d.spin(20 * MS))
        if k > 100:
            target = d.t_ns + 100 * MS
            predicted.append((est.predicted_state(d.t_ns).velocity[0], target))
            newest.append((est.current_state(d.t_ns).velocity[0], target))
    d.spin(200 * MS)  # let the truth run past the last prediction target

    def rms(pairs) -> float:
        return math.sqrt(np.mean([(v - d.truth_at(t)[3]) ** 2 for v, t in pairs]))

    assert rms(predicted) < 0.5 * rms(newest)
    assert rms(predicted) < 0.1


def _nav(t_ns: int, **kw) -> Navdata:
    f = dict(roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, vz_mps=0.0,
             altitude_m=1.0, battery_pct=90.0, state=FlightState.HOVERING)
    f.update(kw)
    return Navdata(Header(0, t_ns, "base_link"), **f)


def test_nan_and_out_of_order_packets_are_rejected_with_a_warning(caplog) -> None:
    est = StateEstimator()
    for k in range(20):
        est.on_navdata(_nav(k * 5 * MS))
    before = est.current_state()
    with caplog.at_level(logging.WARNING, logger="monoexplore.fusion"):
        est.on_navdata(_nav(200 * MS, roll_rad=float("nan")))
        est.on_navdata(_nav(50 * MS, vx_mps=5.0))  # goes back in time
        est.on_slam(SlamObservation(210 * MS, np.full((4, 4), np.nan), TrackingQuality.GOOD))
        est.on_cmd(CmdVel(linear_x=float("inf")), 210 * MS)
    after = est.current_state()
    assert est.rejected == {"navdata": 2, "slam": 1, "cmd": 1}
    assert "non-finite roll_rad" in caplog.text and "out of order" in caplog.text
    assert "rigid" in caplog.text
    assert after.stamp_ns == before.stamp_ns
    assert np.array_equal(after.x, before.x) and np.array_equal(after.P, before.P)
    assert np.all(np.isfinite(after.x))


def test_wrong_message_types_raise_a_clear_error() -> None:
    from monoexplore.errors import SensorError

    est = StateEstimator()
    with pytest.raises(SensorError, match="Navdata"):
        est.on_navdata("not navdata")  # type: ignore[arg-type]
    with pytest.raises(SensorError, match="4x4"):
        SlamObservation(0, np.eye(3), TrackingQuality.GOOD)


def test_state_is_stale_without_navdata() -> None:
    est = StateEstimator()
    assert est.predicted_state(0).stale
    est.on_navdata(_nav(0))
    assert not est.predicted_state(100 * MS).stale
    assert est.predicted_state(1000 * MS).stale
