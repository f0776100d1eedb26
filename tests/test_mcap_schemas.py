"""ROS 2 schemas and converters: every message type survives CDR encoding (mcap-ros2-support)
exactly where the ROS type allows, decodes identically with rosbags, and the standard
definitions are field-for-field ROS 2 Humble's."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from monoexplore.bus import EncodeOptions, ImageFormat, RecordingError
from monoexplore.bus.ros2_msgdefs import MSGDEFS, concatenated_msgdef, dependencies, full_name
from monoexplore.bus.ros2_schemas import (
    CODECS,
    codec_for_ros_type,
    codec_for_type,
    restore_float32,
    time_from_ros,
    time_to_ros,
)
from monoexplore.errors import SensorError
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

H = Header(17, 12_345_678_901, "map")


def cdr_roundtrip(msg: object, opts: EncodeOptions | None = None) -> tuple[object, bytes]:
    codec = codec_for_type(type(msg))
    text = concatenated_msgdef(codec.ros_type)
    raw = serialize_dynamic(codec.ros_type, text)[codec.ros_type](
        codec.encode(msg, opts or EncodeOptions()))
    obj = generate_dynamic(codec.ros_type, text)[codec.ros_type](raw)
    seq = msg.header.seq if codec.has_header else 0
    return codec.decode(obj, seq), raw


def assert_same(a: object, b: object) -> None:
    """Equal field by field; arrays equal with the same dtype; int 0 and float 0.0 alike."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and type(a) is not bool:
        assert a == b or (math.isnan(a) and math.isnan(b))
        return
    assert type(a) is type(b)
    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name))
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    elif isinstance(a, tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b)
    else:
        assert a == b


def _pose(seq: int = 3, x: float = 1.25) -> PoseStamped:
    return PoseStamped(Header(seq, 5_000_000_123, "map"), (x, -2.5, 0.987654321),
                       (0.1, -0.2, 0.3, math.sqrt(1 - 0.14)))


EXACT = [
    _pose(),
    CmdVel(0.3, -0.1, 0.25, -1.0),
    Navdata(H, 0.01, -0.02, 3.1, 0.4, -0.3, 0.05, 1.02, 87.5, FlightState.HOVERING,
            (0.1, 0.2, 0.3), (0.0, 0.0, 9.81)),
    Path(H, (_pose(0, 1.0), _pose(0, 2.0))),
    Path(H, ()),
    PointCloud(H, np.random.default_rng(0).normal(size=(50, 3))),
    PointCloud(H, np.random.default_rng(1).normal(size=(7, 3)).astype(np.float32),
               np.arange(7, dtype=np.int64)),
    PointCloud(H, np.zeros((0, 3))),
    OccupancyGrid(H, 0.1, 4, 3, (-1.5, 2.0),
                  np.array([-1, 0, 100, 50, 1, 2, 3, 4, 5, 6, 7, -1], np.int8)),
    GridCells(H, 0.1, 0.1, np.array([[0.05, 0.15], [1.25, -3.35]])),
    Strategy(H, DroneState.SENDING_ACTION, 1.5, -0.25, 1.0, 0.5, 0.98, Direction.SHIFT, -45,
             Rotation.ANTICLOCKWISE),
    Event(H, "tracking_lost", {"quality": "lost", "n": 3, "xy": [1.5, -2.0], "none": None}),
    SlamReport(H, SlamState.TRACKING, TrackingQuality.POOR, 2, 57, True,
               ("keyframe_added", "relocalised")),
    SlamReport(H, SlamState.INITIALISING, TrackingQuality.LOST, 0, 0, False),
    Altimeter(H, 1.5),
    Altimeter(H, float("nan")),  # no echo
    Image(H, np.tile(np.arange(64, dtype=np.uint8), (48, 1))),  # mono, PNG: exact
]


@pytest.mark.parametrize("msg", EXACT, ids=lambda m: type(m).__name__)
def test_round_trip_is_exact(msg: object) -> None:
    back, raw = cdr_roundtrip(msg, EncodeOptions(image_format=ImageFormat.PNG))
    assert raw[:4] == b"\x00\x01\x00\x00"  # CDR little-endian encapsulation header
    assert_same(back, msg)


def test_poses_nested_in_a_path_lose_their_seq() -> None:
    """ROS 2 headers have no seq; only the top-level one travels (as the MCAP sequence)."""
    back, _ = cdr_roundtrip(Path(H, (_pose(seq=5),)))
    assert back.header.seq == H.seq and back.poses[0].header.seq == 0
    assert back.poses[0].position == _pose().position


def test_every_codec_is_exercised_and_unique() -> None:
    assert {type(m) for m in EXACT} == {c.msg_type for c in CODECS}
    assert len({c.ros_type for c in CODECS}) == len(CODECS)
    for c in CODECS:
        assert codec_for_ros_type(c.ros_type) is c
        assert codec_for_ros_type(c.ros_type.replace("/msg/", "/")) is c


def test_float32_fields_come_back_as_the_shortest_decimal() -> None:
    s = Strategy(H, DroneState.DRONE_HOVERING, 0.1, 2.3, 1.0, -0.7, 1.05, Direction.FORWARD, 0,
                 Rotation.CLOCKWISE)
    back, _ = cdr_roundtrip(s)
    assert (back.x, back.y, back.yaw, back.altitude) == (0.1, 2.3, -0.7, 1.05)
    odd = math.pi  # not a short decimal: float32 precision, no better
    assert restore_float32(odd) == pytest.approx(odd, rel=2**-24)
    assert restore_float32(odd) == float(str(np.float32(odd)))


def test_colour_jpeg_is_close_and_png_is_exact() -> None:
    rng = np.random.default_rng(2)
    small = rng.integers(0, 255, (9, 16, 3), np.uint8)
    rgb = np.kron(small, np.ones((40, 40, 1), np.uint8))  # 360 x 640, smooth blocks
    img = Image(Header(1, 2, "camera"), rgb)
    back, raw = cdr_roundtrip(img)
    assert back.data.shape == rgb.shape and back.data.dtype == np.uint8
    err = np.abs(back.data.astype(int) - rgb.astype(int))
    assert err.mean() < 3.0  # JPEG q=90 on flat blocks; a channel swap would be ~100
    assert len(raw) < rgb.nbytes / 10
    png, _ = cdr_roundtrip(img, EncodeOptions(image_format=ImageFormat.PNG))
    assert np.array_equal(png.data, rgb)


def test_event_detail_with_numpy_and_enums_becomes_plain_json() -> None:
    ev = Event(H, "rescale", {"factor": np.float64(1.25), "n": np.int64(4),
                              "fixed": np.array([1.0, 2.0]), "state": DroneState.DRONE_MOVING,
                              "obj": object})
    back, _ = cdr_roundtrip(ev)
    assert back.detail["factor"] == 1.25 and back.detail["n"] == 4
    assert back.detail["fixed"] == [1.0, 2.0] and back.detail["state"] == 1
    assert back.detail["obj"] == repr(object)
    keyed, _ = cdr_roundtrip(Event(H, "k", {DroneState.DRONE_MOVING: 1, (1, 2): {"in": 2}}))
    assert keyed.detail == {"1": 1, "(1, 2)": {"in": 2}}  # IntEnum key: JSON writes its int


@given(st.integers(min_value=-(2**31) * 10**9, max_value=(2**31 - 1) * 10**9))
def test_stamp_conversion_is_exact(ns: int) -> None:
    t = time_to_ros(ns)
    assert 0 <= t["nanosec"] < 10**9
    assert time_from_ros(type("T", (), t)) == ns


_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(st.tuples(_any_float, _any_float, _any_float),
       st.lists(st.tuples(_any_float, _any_float, _any_float), max_size=20),
       st.text(max_size=12))
def test_float64_fields_round_trip_bit_exactly(xyz: tuple, pts: list, frame: str) -> None:
    pose = PoseStamped(Header(1, 2, frame), xyz, (0.0, 0.0, 0.0, 1.0))
    back, _ = cdr_roundtrip(pose)
    assert_same(back, pose)
    cloud = PointCloud(Header(1, 2, frame), np.array(pts, dtype=float).reshape(-1, 3))
    back, _ = cdr_roundtrip(cloud)
    assert back.points.tobytes() == cloud.points.tobytes()


def test_stamp_out_of_int32_seconds_is_an_error() -> None:
    with pytest.raises(SensorError, match="int32"):
        time_to_ros(2**31 * 10**9)


@pytest.mark.parametrize(
    ("msg", "needle"),
    [
        (PointCloud(H, np.zeros((4, 2))), r"\(N, 3\)"),
        (PointCloud(H, np.zeros((4, 3)), np.zeros(3)), "observations"),
        (OccupancyGrid(H, 0.1, 3, 3, (0.0, 0.0), np.zeros(8, np.int8)), "width\\*height"),
        (Image(H, np.zeros((4, 4), np.float32)), "uint8"),
        (Image(H, np.zeros((4, 4, 4), np.uint8)), "uint8"),
    ],
)
def test_bad_messages_are_rejected_with_a_clear_error(msg: object, needle: str) -> None:
    with pytest.raises(SensorError, match=needle):
        codec_for_type(type(msg)).encode(msg, EncodeOptions())


def test_unknown_types_are_named() -> None:
    with pytest.raises(RecordingError, match="no ROS 2 conversion for int"):
        codec_for_type(int)
    with pytest.raises(RecordingError, match="std_msgs/msg/String"):
        codec_for_ros_type("std_msgs/msg/String")
    with pytest.raises(RecordingError, match="no ROS 2 message definition"):
        concatenated_msgdef("foo_msgs/Bar")


def test_standard_definitions_are_ros2_humbles() -> None:
    humble = get_typestore(Stores.ROS2_HUMBLE)
    standard = [n for n in MSGDEFS if not n.startswith("monoexplore_msgs/")]
    assert len(standard) == 16
    for name in standard:
        ours = get_types_from_msg(MSGDEFS[name], full_name(name))[full_name(name)]
        assert ours == humble.fielddefs[full_name(name)], name


def test_concatenated_text_lists_each_dependency_once() -> None:
    text = concatenated_msgdef("nav_msgs/msg/Path")
    deps = dependencies("nav_msgs/msg/Path")
    assert deps == ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseStamped",
                    "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion"]
    assert text.count("MSG: ") == len(deps)


@pytest.mark.parametrize("msg", EXACT[:-1], ids=lambda m: type(m).__name__)
def test_rosbags_decodes_our_bytes_to_the_same_values(msg: object) -> None:
    codec = codec_for_type(type(msg))
    _, raw = cdr_roundtrip(msg)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(concatenated_msgdef(codec.ros_type), codec.ros_type))
    for dep in dependencies(codec.ros_type):
        store.register(get_types_from_msg(MSGDEFS[dep], full_name(dep)))
    obj = store.deserialize_cdr(raw, codec.ros_type)
    if codec.has_header:
        assert time_from_ros(obj.header.stamp) == msg.header.stamp_ns
        assert obj.header.frame_id == msg.header.frame_id
    assert_same(codec.decode(_RosbagsView(obj), msg.header.seq if codec.has_header else 0),
                msg)


class _RosbagsView:
    """rosbags gives numpy arrays for primitive arrays; our decoders take sequences or bytes."""

    def __init__(self, obj: object) -> None:
        self._obj = obj

    def __getattr__(self, name: str) -> object:
        v = getattr(self._obj, name)
        if isinstance(v, np.ndarray):
            return v.tobytes() if v.dtype == np.uint8 else v.tolist()
        if isinstance(v, list):  # string[] stays strings; message arrays get the view
            return [x if isinstance(x, str) else _RosbagsView(x) for x in v]
        if hasattr(v, "__dataclass_fields__") or hasattr(v, "__msgtype__"):
            return _RosbagsView(v)
        return v
