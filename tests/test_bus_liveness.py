"""Liveness under the simulation clock: exact answers from integer-ns receipt times."""

from __future__ import annotations

import math

import pytest

from monoexplore.bus import (
    Bus,
    InputWatch,
    Liveness,
    LivenessConfig,
    TopicRegistry,
    TopicSpec,
    default_registry,
)
from monoexplore.bus.liveness import rate_bounds_hz
from monoexplore.clock import SimClock
from monoexplore.errors import ConfigError
from monoexplore.messages import CmdVel, Header, PoseStamped

MS = 1_000_000
POSE = TopicSpec("/pose", PoseStamped, 30.0, False, 0.11, min_rate_hz=20.0)


def _pose(seq: int = 0) -> PoseStamped:
    return PoseStamped(Header(seq, 0, "map"), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def test_an_input_that_never_arrived_is_not_alive() -> None:
    st = InputWatch(POSE).status(5_000 * MS)
    assert (st.received, st.alive, st.ok, st.age_s) == (0, False, False, math.inf)


def test_alive_until_exactly_stale_after_s() -> None:
    w = InputWatch(POSE)
    w.observe(1_000 * MS)
    assert w.status(1_110 * MS).alive  # age 0.110 s == limit: still alive
    assert not w.status(1_110 * MS + 1).alive  # 1 ns later: stale
    assert w.status(1_050 * MS).age_s == pytest.approx(0.05)


def test_rate_is_counted_over_the_window_and_judged_against_min_rate() -> None:
    w = InputWatch(POSE, LivenessConfig(rate_window_s=1.0))
    period = 40 * MS  # 25 Hz: above min_rate_hz 20, below 30 nominal
    for k in range(51):
        w.observe(k * period)
    st = w.status(50 * period)  # 2 s in; window (1.0, 2.0] s holds 25 receipts
    assert st.rate_hz == pytest.approx(25.0)
    assert st.on_rate and st.ok


def test_too_slow_is_alive_but_off_rate() -> None:
    spec = TopicSpec("/nav", PoseStamped, 200.0, False, 0.1, min_rate_hz=100.0)
    w = InputWatch(spec)
    for k in range(200):  # 80 Hz for 2.5 s: each gap 12.5 ms < stale limit 100 ms
        w.observe(k * 12_500_000)
    st = w.status(199 * 12_500_000)
    assert st.alive and not st.on_rate and not st.ok
    assert st.rate_hz == pytest.approx(80.0)


def test_too_fast_is_off_rate() -> None:
    spec = TopicSpec("/x", PoseStamped, 10.0, False, 1.0)
    w = InputWatch(spec, LivenessConfig(max_rate_fraction=2.0))
    for k in range(60):  # 30 Hz on a 10 Hz topic: a doubled (tripled) publisher
        w.observe(k * 33 * MS + 1)
    assert not w.status(59 * 33 * MS + 1).on_rate


def test_first_window_is_judged_by_staleness_alone() -> None:
    w = InputWatch(POSE)
    w.observe(0)
    st = w.status(50 * MS)
    assert st.rate_hz is None and st.on_rate and st.ok


def test_default_min_rate_is_a_fraction_of_the_nominal_rate() -> None:
    spec = TopicSpec("/x", PoseStamped, 30.0, False, 0.5)
    assert rate_bounds_hz(spec, LivenessConfig(min_rate_fraction=0.8)) == pytest.approx((24, 60))
    assert rate_bounds_hz(TopicSpec("/e", PoseStamped, None, True, None), LivenessConfig()) is None


def test_event_driven_topic_needs_only_to_have_arrived() -> None:
    w = InputWatch(TopicSpec("/e", PoseStamped, None, True, None))
    assert not w.status(0).alive
    w.observe(0)
    assert w.status(10**12).ok  # no staleness limit, no rate


@pytest.mark.parametrize("kwargs", [{"rate_window_s": 0.0}, {"min_rate_fraction": 1.5},
                                    {"max_rate_fraction": 1.0}])
def test_bad_config_is_rejected(kwargs: dict) -> None:
    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        LivenessConfig(**kwargs)


def test_liveness_on_the_bus_reports_what_to_do() -> None:
    """The controller's view: /ekf/pose at 30 Hz is fine; when it stops for > 110 ms the
    report names it stale (-> hover); /cmd_vel never came."""
    clock = SimClock()
    bus = Bus(clock, default_registry())
    live = Liveness(bus, ["/ekf/pose", "/cmd_vel"])
    for k in range(45):  # 1.5 s at 30 Hz
        clock.set_ns(k * 33_333_333)
        bus.publish("/ekf/pose", _pose(k))
    rep = live.check()
    assert rep.inputs["/ekf/pose"].ok
    # a trailing-window count is exact to one message: 31 receipts fall in (0.467, 1.467] s
    assert rep.inputs["/ekf/pose"].rate_hz == pytest.approx(30.0, abs=1.0)
    assert rep.stale == ("/cmd_vel",) and not rep.ok
    assert rep.describe() == "/cmd_vel never received"
    clock.advance_ns(120 * MS)
    rep = live.check()
    assert set(rep.stale) == {"/ekf/pose", "/cmd_vel"}
    assert "/ekf/pose stale for 0.120 s" in rep.describe()
    bus.publish("/cmd_vel", CmdVel())
    bus.publish("/ekf/pose", _pose(99))
    assert live.check().inputs["/ekf/pose"].alive
    live.close()
    bus.publish("/cmd_vel", CmdVel())
    assert live.watches["/cmd_vel"].status(clock.now_ns()).received == 1  # closed: not counted


def test_batched_arrivals_like_the_simulator_still_count_as_on_rate() -> None:
    """drone.spin(100 ms) hands over navdata 20 at a time; the 1 s window still sees 200 Hz."""
    reg = TopicRegistry([TopicSpec("/nav", PoseStamped, 200.0, False, 0.15, min_rate_hz=100.0)])
    clock = SimClock()
    bus = Bus(clock, reg)
    live = Liveness(bus, ["/nav"])
    for batch in range(30):
        clock.set_ns((batch + 1) * 100 * MS)
        for _ in range(20):
            bus.publish("/nav", _pose())
    st = live.check().inputs["/nav"]
    assert st.ok and st.rate_hz == pytest.approx(200.0)
