"""McapRecorder -> file -> read_recording / rosbags: the recording holds every logged message,
in publish order, with the bus clock as log time; truncated files read to their last chunk."""

from __future__ import annotations

import math
from pathlib import Path as FsPath

import cv2
import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader

from monoexplore.bus import (
    Bus,
    EncodeOptions,
    ImageFormat,
    McapRecorder,
    RecorderConfig,
    RecordingError,
    TopicError,
    TopicSpec,
    default_registry,
    read_recording,
    repair_recording,
    replay,
    scan_recording,
)
from monoexplore.clock import SimClock
from monoexplore.messages import (
    Altimeter,
    CmdVel,
    Direction,
    DroneState,
    Event,
    FlightState,
    GridCells,
    Header,
    Image,
    Navdata,
    OccupancyGrid,
    Path,
    PointCloud,
    PoseStamped,
    Rotation,
    SlamReport,
    SlamState,
    Strategy,
    TrackingQuality,
)
from test_mcap_schemas import assert_same

MS = 1_000_000
PNG = RecorderConfig(encode=EncodeOptions(image_format=ImageFormat.PNG))


def _h(clock: SimClock, seq: int, frame: str = "map") -> Header:
    return Header(seq, clock.now_ns(), frame)


def _session(bus: Bus, clock: SimClock, steps: int = 40) -> list[tuple[str, int, object]]:
    """A scripted flight-like session on every project topic; returns what was published."""
    rng = np.random.default_rng(0)
    img = np.kron(rng.integers(0, 255, (9, 16, 3), np.uint8), np.ones((24, 24, 1), np.uint8))
    out: list[tuple[str, int, object]] = []

    def pub(topic: str, msg: object) -> None:
        bus.publish(topic, msg)
        out.append((topic, clock.now_ns(), msg))

    poses: list[PoseStamped] = []
    for k in range(steps):
        clock.advance_ns(10 * MS)
        pub("/drone/navdata", Navdata(_h(clock, k, "base_link"), 0.01 * k, 0.0, 0.1, 0.2, 0.0,
                                      0.0, 1.0, 90.0 - k, FlightState.FLYING))
        if k % 3 == 0:
            pub("/drone/image", Image(_h(clock, k // 3, "camera"), img))
            pose = PoseStamped(_h(clock, k // 3), (0.1 * k, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
            pub("/slam/pose", pose)
            pub("/ekf/pose", pose)
            pub("/cmd_vel", CmdVel(0.1, 0.0, 0.0, -0.05 * k))
            # ROS 2 headers have no seq: poses nested in a Path come back with seq 0
            poses.append(PoseStamped(Header(0, pose.header.stamp_ns, "map"), pose.position,
                                     pose.orientation))
        if k % 4 == 0:
            pub("/drone/altimeter", Altimeter(_h(clock, k // 4, "base_link"), 1.0 + 0.001 * k))
        if k % 20 == 0:
            pub("/slam/points", PointCloud(_h(clock, k), rng.normal(size=(30, 3)),
                                           np.arange(30)))
            pub("/map/occupancy", OccupancyGrid(_h(clock, k), 0.1, 5, 4, (-0.25, -0.2),
                                                rng.integers(-1, 101, 20).astype(np.int8)))
            pub("/map/visited", GridCells(_h(clock, k), 0.1, 0.1, rng.normal(size=(6, 2))))
            pub("/ekf/path", Path(_h(clock, k), tuple(poses)))
            pub("/planner/strategy", Strategy(_h(clock, k), DroneState.SENDING_ACTION, 1.5, 0.5,
                                              1.0, 0.25, 1.0, Direction.FORWARD, 30,
                                              Rotation.CLOCKWISE))
            pub("/planner/target", PoseStamped(_h(clock, k), (1.5, 0.5, 1.0), (0, 0, 0, 1.0)))
            pub("/events", Event(_h(clock, k), "target_reached", {"k": k}))
    return out


@pytest.mark.parametrize("threaded", [False, True])
def test_recording_reads_back_exactly_in_publish_order(tmp_path: FsPath, threaded: bool) -> None:
    clock = SimClock()
    bus = Bus(clock)
    path = tmp_path / "run.mcap"
    cfg = RecorderConfig(threaded=threaded, encode=PNG.encode)
    with McapRecorder(path, bus, cfg, metadata={"room": "airlab"}) as rec:
        published = _session(bus, clock)
    assert sum(rec.written.values()) == len(published)
    got = list(read_recording(path))
    assert [(m.topic, m.log_time_ns) for m in got] == [(t, ns) for t, ns, _ in published]
    for m, (_, _, msg) in zip(got, published, strict=True):
        assert_same(m.msg, msg)
    cmd_seqs = [m.sequence for m in got if m.topic == "/cmd_vel"]
    assert cmd_seqs == list(range(len(cmd_seqs)))  # headerless: a per-topic counter
    info = scan_recording(path)
    assert info.complete and info.message_count == len(published)
    assert info.metadata["monoexplore"]["room"] == "airlab"
    assert info.topics["/drone/image"] == ("sensor_msgs/msg/CompressedImage", 14)
    assert (info.start_ns, info.end_ns) == (10 * MS, 400 * MS)


def test_rosbags_reads_every_topic_of_our_file(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    path = tmp_path / "run.mcap"
    with McapRecorder(path, bus):  # default: JPEG images, threaded
        published = _session(bus, clock)
    by_topic: dict[str, list] = {}
    with AnyReader([path]) as reader:
        assert reader.message_count == len(published)
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw,
                                                                                  conn.msgtype)))
    assert types["/planner/strategy"] == "monoexplore_msgs/msg/Strategy"
    assert types["/slam/points"] == "sensor_msgs/msg/PointCloud2"
    assert set(by_topic) == {t for t, _, _ in published}
    ours = {t: [m for tt, _, m in published if tt == t] for t in by_topic}
    strat = by_topic["/planner/strategy"][0][1]
    assert (strat.drone_state, strat.direction, strat.degree) == (3, "FORWARD", 30)
    assert strat.x == pytest.approx(1.5)
    cloud_msg, cloud = ours["/slam/points"][0], by_topic["/slam/points"][0][1]
    xyz = np.frombuffer(cloud.data.tobytes(), dtype=np.dtype(
        {"names": [f.name for f in cloud.fields], "offsets": [f.offset for f in cloud.fields],
         "formats": ["<f8", "<f8", "<f8", "<i4"], "itemsize": cloud.point_step}))
    assert np.array_equal(np.stack([xyz["x"], xyz["y"], xyz["z"]], 1), cloud_msg.points)
    grid = by_topic["/map/occupancy"][0][1]
    assert np.array_equal(grid.data, ours["/map/occupancy"][0].data)
    assert grid.info.width == 5 and grid.info.resolution == pytest.approx(0.1)
    jpeg = by_topic["/drone/image"][0][1]
    assert jpeg.format == "jpeg"
    rgb = cv2.cvtColor(cv2.imdecode(jpeg.data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.abs(rgb.astype(int) - ours["/drone/image"][0].data).mean() < 4.0
    nav = by_topic["/drone/navdata"][5][1]
    assert nav.battery_pct == 85.0 and nav.state == 2
    assert by_topic["/drone/altimeter"][0][1].radiation_type == 0
    assert by_topic["/cmd_vel"][1][1].angular.z == pytest.approx(-0.15)
    assert len(by_topic["/ekf/path"][1][1].poses) == 7
    ev = by_topic["/events"][1][1]
    assert (ev.name, ev.detail_json) == ("target_reached", '{"k": 20}')
    stamps = [s for s, _ in by_topic["/ekf/pose"]]
    assert stamps == [ns for t, ns, _ in published if t == "/ekf/pose"]  # log time = bus clock


def _chunks(path: FsPath) -> list[Chunk]:
    """The chunks on disk, also of a file still being written (no footer yet)."""
    out: list[Chunk] = []
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    out.append(rec)
        except EndOfFile:
            pass
    return out


def test_chunks_close_every_flush_interval_of_log_time(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    path = tmp_path / "run.mcap"
    cfg = RecorderConfig(flush_interval_s=0.5, threaded=False, chunk_size_bytes=1 << 30)
    with McapRecorder(path, bus, cfg, topics=["/ekf/pose"]):
        for k in range(300):  # 3 s at 100 Hz
            clock.set_ns(k * 10 * MS)
            bus.publish("/ekf/pose", PoseStamped(_h(clock, k), (k, 0, 0), (0, 0, 0, 1.0)))
    chunks = _chunks(path)
    assert len(chunks) == 6  # 51 messages = 0.5 s per chunk, 300 messages
    for c in chunks:  # the message that reaches the interval closes the chunk it joined
        assert c.message_end_time - c.message_start_time <= 500 * MS


def test_a_truncated_file_reads_to_its_last_complete_chunk_and_repairs(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    path = tmp_path / "run.mcap"
    cfg = RecorderConfig(flush_interval_s=0.1, threaded=False)
    with McapRecorder(path, bus, cfg):
        published = _session(bus, clock, steps=100)
    data = path.read_bytes()
    full = [m.log_time_ns for m in read_recording(path)]
    previous = -1
    for frac in (0.0, 0.001, 0.3, 0.6, 0.9, 0.999):
        cut = tmp_path / f"cut_{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        got = list(read_recording(cut))
        assert [m.log_time_ns for m in got] == full[: len(got)]  # a prefix, nothing invented
        assert len(got) >= previous
        previous = len(got)
        info = scan_recording(cut)
        assert not info.complete
        fixed = repair_recording(cut, tmp_path / f"fixed_{frac}.mcap")
        assert fixed.complete and fixed.message_count == len(got)
        if got:
            with AnyReader([tmp_path / f"fixed_{frac}.mcap"]) as reader:
                assert reader.message_count == len(got)
    assert previous == len(published)  # the last 0.1 % is summary and footer, no messages
    assert 0 < len(list(read_recording(tmp_path / "cut_0.3.mcap"))) < len(published)


def test_replay_feeds_recorded_messages_back_at_their_log_times(tmp_path: FsPath) -> None:
    """A deterministic consumer makes the same decisions live and in replay."""

    def decide(pose: PoseStamped, cloud: PointCloud | None) -> tuple[int, float]:
        n = 0 if cloud is None else int((cloud.points[:, 0] > pose.position[0]).sum())
        return n, round(pose.position[0] * 3.0, 9)

    def wire(bus: Bus, clock: SimClock) -> list:
        decisions: list = []
        cloud = bus.subscribe_latest("/slam/points")
        bus.subscribe("/ekf/pose", lambda p: decisions.append((clock.now_ns(),
                                                               decide(p, cloud.msg))))
        return decisions

    clock = SimClock()
    bus = Bus(clock)
    live = wire(bus, clock)
    path = tmp_path / "run.mcap"
    with McapRecorder(path, bus, threaded_config := RecorderConfig(threaded=True)):
        _session(bus, clock, steps=60)
    assert threaded_config.threaded
    clock2 = SimClock()
    bus2 = Bus(clock2)
    again = wire(bus2, clock2)
    n = replay(read_recording(path, topics=["/ekf/pose", "/slam/points"]), bus2, clock2)
    assert n == len(live) + 3  # every pose plus the three clouds
    assert again == live


def test_attachments_and_explicit_flush(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    path = tmp_path / "run.mcap"
    with McapRecorder(path, bus, RecorderConfig(threaded=False)) as rec:
        rec.add_attachment("camera_info.yaml", b"image_width: 640\n", "application/yaml", 0)
        rec.add_metadata("run", {"seed": 3})
        bus.publish("/cmd_vel", CmdVel())
        rec.flush()
        assert len(_chunks(path)) == 1  # on disk before the file is finished
    info = scan_recording(path)
    assert info.attachments == ["camera_info.yaml"] and info.metadata["run"] == {"seed": "3"}


def test_recorder_errors_are_clear(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    with pytest.raises(RecordingError, match="cannot create recording"):
        McapRecorder(tmp_path / "no" / "such" / "dir.mcap", bus).start()
    with pytest.raises(TopicError, match="unknown topic"):
        McapRecorder(tmp_path / "x.mcap", bus, topics=["/nope"])
    rec = McapRecorder(tmp_path / "x.mcap", bus, RecorderConfig(threaded=False))
    with rec:
        with pytest.raises(RecordingError, match=r"/slam/points: cannot convert PointCloud"):
            bus.publish("/slam/points", PointCloud(_h(clock, 0), np.zeros((3, 2))))
        with pytest.raises(RecordingError, match="already started"):
            rec.start()
    rec.close()  # idempotent
    bus.publish("/cmd_vel", CmdVel())  # after close: not subscribed any more, no error
    with pytest.raises(RecordingError, match="is closed"):
        rec.add_metadata("late", {})


def test_a_failure_in_the_writer_thread_surfaces(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    rec = McapRecorder(tmp_path / "x.mcap", bus)
    rec.start()
    bus.publish("/map/occupancy", OccupancyGrid(_h(clock, 0), 0.1, 3, 3, (0, 0),
                                                np.zeros(2, np.int8)))
    with pytest.raises(RecordingError, match=r"/map/occupancy: cannot convert.*width\*height"):
        rec.close()
    assert scan_recording(tmp_path / "x.mcap").complete  # the file is still finished


def test_reading_a_file_that_is_not_mcap_is_an_error(tmp_path: FsPath) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(read_recording(bad))
    with pytest.raises(RecordingError, match="cannot open"):
        scan_recording(tmp_path / "missing.mcap")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert list(read_recording(empty)) == [] and not scan_recording(empty).complete


def test_nan_altimeter_and_float32_fields_in_a_file(tmp_path: FsPath) -> None:
    clock = SimClock()
    bus = Bus(clock)
    path = tmp_path / "run.mcap"
    with McapRecorder(path, bus, topics=["/drone/altimeter"]):
        bus.publish("/drone/altimeter", Altimeter(_h(clock, 0), float("nan")))
        bus.publish("/drone/altimeter", Altimeter(_h(clock, 1), 0.35))
    a, b = (m.msg for m in read_recording(path))
    assert math.isnan(a.range_m) and b.range_m == 0.35


def test_a_file_with_a_foreign_type_names_the_topic(tmp_path: FsPath) -> None:
    from mcap_ros2.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f, Writer(f) as w:
        schema = w.register_msgdef("std_msgs/msg/String", "string data\n")
        w.write_message("/chatter", schema, {"data": "hi"}, log_time=5)
    assert scan_recording(path).topics == {"/chatter": ("std_msgs/msg/String", 1)}
    with pytest.raises(RecordingError, match=r"/chatter at log time 5 ns.*std_msgs/msg/String"):
        list(read_recording(path))
    assert list(read_recording(path, topics=["/ekf/pose"])) == []


def test_recording_before_start_is_an_error(tmp_path: FsPath) -> None:
    rec = McapRecorder(tmp_path / "x.mcap", Bus(SimClock()))
    with pytest.raises(RecordingError, match="not started"):
        rec.record("/cmd_vel", CmdVel(), 0)


def test_a_recording_from_before_the_typed_slam_status_reads_as_the_type(
        tmp_path: FsPath) -> None:
    """Issue 12: ``/slam/status`` was an ``Event`` named ``slam_track`` with a detail dict;
    such a recording reads back as :class:`SlamReport` (replay, the station and the tuning
    scripts all see one type)."""
    clock = SimClock()
    legacy = TopicSpec("/slam/status", Event, 30.0, True, 0.5)
    bus = Bus(clock, default_registry().extended(legacy))
    path = tmp_path / "old.mcap"
    h = Header(4, 33 * MS, "slam")
    with McapRecorder(path, bus, PNG):
        clock.set_ns(40 * MS)
        bus.publish("/slam/status", Event(h, "slam_track", {
            "quality": "good", "state": "tracking", "map_id": 3, "tracked": 120,
            "has_pose": True, "events": ["relocalised"]}))
    (got,) = list(read_recording(path, ["/slam/status"]))
    assert got.msg == SlamReport(h, SlamState.TRACKING, TrackingQuality.GOOD, 3, 120, True,
                                 ("relocalised",))
    assert got.msg.good
