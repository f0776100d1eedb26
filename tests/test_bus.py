"""The topic registry and the bus: typed publish/subscribe, FIFO dispatch, Latest, Inbox."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable
from pathlib import Path as FsPath

import numpy as np
import pytest

from monoexplore.bus import (
    TOPICS,
    Bus,
    InProcessTransport,
    Subscription,
    TopicError,
    TopicRegistry,
    TopicSpec,
    Worker,
    default_registry,
)
from monoexplore.bus.ros2_schemas import codec_for_type
from monoexplore.clock import SimClock
from monoexplore.errors import ConfigError
from monoexplore.messages import Altimeter, CmdVel, Header, Image, Navdata, PoseStamped

DOCS = FsPath(__file__).resolve().parents[1] / "docs" / "bus.md"


def _pose(seq: int, x: float = 0.0) -> PoseStamped:
    return PoseStamped(Header(seq, seq * 1000, "map"), (x, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def _registry() -> TopicRegistry:
    return TopicRegistry([
        TopicSpec("/a", PoseStamped, None, True, None),
        TopicSpec("/b", PoseStamped, None, True, None),
        TopicSpec("/cmd", CmdVel, 10.0, False, 0.5),
    ])


# --- registry ----------------------------------------------------------------------------------


def test_project_table_is_valid_and_every_type_is_recordable() -> None:
    reg = default_registry()
    assert len(reg) == len(TOPICS)
    for spec in reg.values():
        assert codec_for_type(spec.msg_type).msg_type is spec.msg_type
    expected = {"/drone/image", "/drone/navdata", "/drone/altimeter", "/cmd_vel", "/slam/pose",
                "/slam/points", "/ekf/pose", "/ekf/path", "/map/occupancy", "/map/visited",
                "/planner/strategy", "/planner/target", "/events"}
    assert set(reg) == expected
    assert reg["/ekf/pose"].stale_after_s == pytest.approx(0.11)  # tum_ardrone's hover limit
    assert reg.of_type(Navdata) == ("/drone/navdata",)
    assert {s.name for s in reg.logged()} == expected


def test_docs_table_lists_every_topic_with_its_type_and_rate() -> None:
    text = DOCS.read_text()
    for spec in TOPICS:
        row = next((ln for ln in text.splitlines() if ln.startswith(f"| `{spec.name}` ")), None)
        assert row is not None, f"docs/bus.md has no row for {spec.name}"
        assert spec.msg_type.__name__ in row
        rate = "event" if spec.rate_hz is None else f"{spec.rate_hz:g}"
        assert re.search(rf"\|\s*{re.escape(rate)}\s*\|", row), (spec.name, row)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"name": "slam/pose"}, "absolute"),
        ({"name": "/slam//pose"}, "absolute"),
        ({"name": "/slam/9pose"}, "absolute"),
        ({"rate_hz": -1.0}, "rate_hz"),
        ({"rate_hz": float("nan")}, "rate_hz"),
        ({"stale_after_s": 0.0}, "stale_after_s"),
        ({"rate_hz": 10.0, "min_rate_hz": 20.0}, "exceeds"),
        ({"rate_hz": None, "min_rate_hz": 2.0}, "needs a rate_hz"),
        ({"msg_type": "PoseStamped"}, "class"),
    ],
)
def test_bad_topic_spec_is_rejected_with_the_field_named(kwargs: dict, needle: str) -> None:
    args = {"name": "/x", "msg_type": PoseStamped, "rate_hz": None, "logged": True,
            "stale_after_s": None, **kwargs}
    with pytest.raises(TopicError, match=needle):
        TopicSpec(**args)


def test_registry_rejects_duplicates_and_names_unknown_topics() -> None:
    spec = TopicSpec("/a", PoseStamped, None, True, None)
    with pytest.raises(TopicError, match="registered twice"):
        TopicRegistry([spec, spec])
    reg = TopicRegistry([spec])
    with pytest.raises(TopicError, match=r"unknown topic '/nope'.*registered: /a"):
        reg["/nope"]
    assert issubclass(TopicError, ConfigError)  # the CLI boundary turns it into one line
    assert set(reg.extended(TopicSpec("/b", CmdVel, None, False, None))) == {"/a", "/b"}


# --- publish / subscribe -----------------------------------------------------------------------


def test_publish_is_type_checked_against_the_registry() -> None:
    bus = Bus(SimClock(), _registry())
    with pytest.raises(TopicError, match="topic /cmd carries CmdVel, got PoseStamped"):
        bus.publish("/cmd", _pose(0))
    with pytest.raises(TopicError, match="unknown topic '/c'"):
        bus.publish("/c", CmdVel())
    with pytest.raises(TopicError, match="unknown topic"):
        bus.subscribe("/zzz", print)
    with pytest.raises(TopicError, match="callable"):
        bus.subscribe("/a", 42)  # type: ignore[arg-type]
    assert bus.counts()["/cmd"] == 0  # a rejected message is not counted
    bus.close()
    with pytest.raises(TopicError, match="closed"):
        bus.publish("/cmd", CmdVel())


def test_every_subscriber_gets_every_message_in_publish_order() -> None:
    bus = Bus(SimClock(), _registry())
    got: list[tuple[str, int]] = []
    bus.subscribe("/a", lambda m: got.append(("1", m.header.seq)))
    bus.subscribe("/a", lambda m: got.append(("2", m.header.seq)))
    for i in range(3):
        bus.publish("/a", _pose(i))
    assert got == [("1", 0), ("2", 0), ("1", 1), ("2", 1), ("1", 2), ("2", 2)]
    assert bus.counts()["/a"] == 3


def test_nested_publication_is_queued_fifo_not_recursive() -> None:
    """A callback that publishes does not pre-empt the other subscribers of the current message:
    delivery is breadth-first, in global publish order."""
    bus = Bus(SimClock(), _registry())
    log: list[str] = []

    def relay(m: PoseStamped) -> None:
        log.append(f"relay a{m.header.seq}")
        bus.publish("/b", _pose(m.header.seq + 100))

    bus.subscribe("/a", relay)
    bus.subscribe("/a", lambda m: log.append(f"second a{m.header.seq}"))
    bus.subscribe("/b", lambda m: log.append(f"b{m.header.seq}"))
    bus.publish("/a", _pose(1))
    assert log == ["relay a1", "second a1", "b101"]


def test_deep_relay_chain_does_not_recurse() -> None:
    bus = Bus(SimClock(), _registry())
    n = [0]

    def again(m: PoseStamped) -> None:
        n[0] += 1
        if m.header.seq < 5000:  # far deeper than Python's recursion limit
            bus.publish("/a", _pose(m.header.seq + 1))

    bus.subscribe("/a", again)
    bus.publish("/a", _pose(0))
    assert n[0] == 5001


def test_a_failing_subscriber_does_not_starve_the_others_and_the_error_surfaces() -> None:
    bus = Bus(SimClock(), _registry())
    got: list[int] = []

    def boom(m: PoseStamped) -> None:
        raise ValueError(f"bad {m.header.seq}")

    bus.subscribe("/a", boom)
    bus.subscribe("/a", lambda m: got.append(m.header.seq))
    with pytest.raises(ValueError, match="bad 7"):
        bus.publish("/a", _pose(7))
    assert got == [7]
    bus.publish("/b", _pose(8))  # the transport is not stuck in "dispatching"


def test_unsubscribe_stops_delivery_even_from_inside_a_callback() -> None:
    bus = Bus(SimClock(), _registry())
    got: list[int] = []
    sub = None

    def once(m: PoseStamped) -> None:
        got.append(m.header.seq)
        sub.close()

    sub = bus.subscribe("/a", once)
    bus.publish("/a", _pose(1))
    bus.publish("/a", _pose(2))
    assert got == [1]
    assert not sub.active
    sub.close()  # idempotent


def test_latest_holds_the_newest_message_and_its_receipt_time() -> None:
    clock = SimClock()
    bus = Bus(clock, _registry())
    latest = bus.subscribe_latest("/a")
    assert latest.msg is None and latest.count == 0 and latest.age_s() == float("inf")
    assert latest.take() is None
    clock.set_ns(2_000_000_000)
    bus.publish("/a", _pose(1))
    clock.set_ns(2_250_000_000)
    bus.publish("/a", _pose(2))
    assert latest.msg.header.seq == 2 and latest.count == 2
    assert latest.received_ns == 2_250_000_000
    clock.set_ns(2_500_000_000)
    assert latest.age_s() == pytest.approx(0.25)
    assert latest.take().header.seq == 2
    assert latest.take() is None  # nothing new since
    bus.publish("/a", _pose(3))
    assert latest.take().header.seq == 3


def test_inbox_drops_the_oldest_when_full_and_counts_it() -> None:
    bus = Bus(SimClock(), _registry())
    inbox = bus.subscribe_inbox("/a", maxlen=2)
    for i in range(5):
        bus.publish("/a", _pose(i))
    assert len(inbox) == 2 and inbox.dropped == 3
    assert [m.header.seq for m in inbox.drain()] == [3, 4]
    assert inbox.get(timeout_s=0) is None
    with pytest.raises(TopicError, match="maxlen"):
        bus.subscribe_inbox("/a", maxlen=0)


def test_inbox_feeds_a_consumer_thread() -> None:
    bus = Bus(SimClock(), _registry())
    inbox = bus.subscribe_inbox("/a", maxlen=1000)
    seen: list[int] = []

    def consume() -> None:
        while (m := inbox.get(timeout_s=5.0)) is not None:
            seen.append(m.header.seq)
            if m.header.seq == 199:
                return

    t = threading.Thread(target=consume)
    t.start()
    for i in range(200):
        bus.publish("/a", _pose(i))
    t.join(timeout=10)
    assert seen == list(range(200))


def test_publishing_from_several_threads_loses_nothing_and_keeps_each_threads_order() -> None:
    bus = Bus(SimClock(), _registry())
    got: list[tuple[int, int]] = []
    bus.subscribe("/a", lambda m: got.append((int(m.position[0]), m.header.seq)))

    def worker(k: int) -> None:
        for i in range(500):
            bus.publish("/a", _pose(i, float(k)))

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(got) == 2000
    for k in range(4):
        assert [s for kk, s in got if kk == k] == list(range(500))


class _RecordingTransport:
    """A fake transport: proves the bus only talks to the Transport protocol."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, object]] = []
        self.inner = InProcessTransport()

    def publish(self, topic: str, msg: object) -> None:
        self.sent.append((topic, msg))
        self.inner.publish(topic, msg)

    def subscribe(self, topic: str, callback: Callable[[object], None]) -> Subscription:
        return self.inner.subscribe(topic, callback)

    def close(self) -> None:
        self.inner.close()


def test_the_transport_is_a_seam() -> None:
    fake = _RecordingTransport()
    bus = Bus(SimClock(), _registry(), transport=fake)
    got: list[CmdVel] = []
    bus.subscribe("/cmd", got.append)
    bus.publish("/cmd", CmdVel(linear_x=0.5))
    assert fake.sent == [("/cmd", CmdVel(linear_x=0.5))] and got == [CmdVel(linear_x=0.5)]


def test_sensor_messages_route_by_type_to_the_project_topics() -> None:
    reg = default_registry()
    clock = SimClock()
    bus = Bus(clock)
    img = Image(Header(0, 0, "camera"), np.zeros((4, 4), np.uint8))
    alt = Altimeter(Header(0, 0, "base_link"), 1.0)
    got: list[object] = []
    bus.subscribe("/drone/image", got.append)
    bus.subscribe("/drone/altimeter", got.append)
    for m in (img, alt):
        (topic,) = reg.of_type(type(m))
        bus.publish(topic, m)
    assert got == [img, alt]


def test_inline_worker_runs_inside_publish() -> None:
    bus = Bus(SimClock(), _registry())
    seen: list[int] = []
    with Worker(bus, "/a", lambda m: seen.append(m.header.seq)) as w:
        bus.publish("/a", _pose(1))
        assert seen == [1]  # already handled when publish returns
        with pytest.raises(TopicError, match="already started"):
            w.start()
    bus.publish("/a", _pose(2))
    assert seen == [1]


def test_threaded_worker_with_maxlen_1_works_on_the_newest_message() -> None:
    bus = Bus(SimClock(), _registry())
    seen: list[int] = []
    gate = threading.Event()

    def slow(m: PoseStamped) -> None:
        gate.wait(5.0)
        seen.append(m.header.seq)

    w = Worker(bus, "/a", slow, threaded=True, maxlen=1).start()
    bus.publish("/a", _pose(0))
    deadline = time.monotonic() + 5.0
    while w._inbox is not None and len(w._inbox) and time.monotonic() < deadline:
        time.sleep(0.001)  # the thread has taken message 0 and waits at the gate
    for i in range(1, 6):
        bus.publish("/a", _pose(i))
    gate.set()
    while len(seen) < 2 and time.monotonic() < deadline:
        time.sleep(0.001)
    w.stop()
    assert seen == [0, 5] and w.dropped == 4


def test_a_failing_threaded_worker_reraises_at_stop() -> None:
    bus = Bus(SimClock(), _registry())

    def boom(m: PoseStamped) -> None:
        raise RuntimeError(f"core failed on {m.header.seq}")

    w = Worker(bus, "/a", boom, threaded=True).start()
    bus.publish("/a", _pose(4))
    deadline = time.monotonic() + 5.0
    while w.error is None and time.monotonic() < deadline:
        time.sleep(0.001)
    with pytest.raises(RuntimeError, match="core failed on 4"):
        w.stop()
