"""Converters between our messages (:mod:`monoexplore.messages`) and ROS 2 messages.

Each :class:`Codec` names the ROS 2 type (schema text in :mod:`~monoexplore.bus.ros2_msgdefs`)
and converts both ways: ``encode(msg, options) -> dict`` (what ``mcap-ros2-support`` serialises
to CDR) and ``decode(ros_obj, seq) -> msg``. ROS 2 headers have no ``seq``; the recorder keeps
it in the MCAP message's ``sequence`` field and hands it back to ``decode``.

Round trips are exact except where a ROS type is narrower (documented in ``docs/bus.md``):
float32 fields (Strategy pose, Range, grid resolution and cell size) are restored to the
shortest decimal that names the float32 (0.1 -> float32 -> 0.1); images are JPEG by default
(PNG is lossless); nested Path poses come back with ``seq = 0``; Event detail is JSON.
"""

from __future__ import annotations

import array
import enum
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from monoexplore.bus.errors import RecordingError
from monoexplore.bus.ros2_msgdefs import short_name
from monoexplore.clock import NS_PER_S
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


class ImageFormat(enum.StrEnum):
    JPEG = "jpeg"  # what Foxglove and image_transport expect; lossy
    PNG = "png"  # lossless, ~3x larger and slower


@dataclass(frozen=True)
class EncodeOptions:
    image_format: ImageFormat = ImageFormat.JPEG
    jpeg_quality: int = 90  # (ours) OpenCV's default is 95
    altimeter_fov_rad: float = 0.5  # (ours) sensor_msgs/Range metadata only
    altimeter_min_range_m: float = 0.0  # DESIGN §6: ultrasound 0-6 m
    altimeter_max_range_m: float = 6.0

    def __post_init__(self) -> None:
        if not 0 <= self.jpeg_quality <= 100:
            raise RecordingError(f"jpeg_quality must be 0-100, got {self.jpeg_quality}")
        ImageFormat(self.image_format)


@dataclass(frozen=True)
class Codec:
    msg_type: type
    ros_type: str  # rosbag2 schema name, e.g. "sensor_msgs/msg/Range"
    encode: Callable[[Any, EncodeOptions], dict]
    decode: Callable[[Any, int], Any]
    has_header: bool = True


# --- primitives ------------------------------------------------------------------------------


def time_to_ros(stamp_ns: int) -> dict:
    """Integer ns -> ``builtin_interfaces/Time`` (floor seconds, 0 <= nanosec < 1e9)."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not -(2**31) <= sec < 2**31:
        raise SensorError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 s)")
    return {"sec": sec, "nanosec": nanosec}


def time_from_ros(t: Any) -> int:
    return int(t.sec) * NS_PER_S + int(t.nanosec)


def header_to_ros(h: Header) -> dict:
    if not isinstance(h, Header):
        raise SensorError(f"expected a Header, got {type(h).__name__}")
    return {"stamp": time_to_ros(h.stamp_ns), "frame_id": str(h.frame_id)}


def header_from_ros(h: Any, seq: int) -> Header:
    return Header(int(seq), time_from_ros(h.stamp), str(h.frame_id))


def restore_float32(value: float) -> float:
    """The shortest decimal that names ``value``'s float32 (0.1 -> float32 -> 0.1)."""
    return float(str(np.float32(value)))


def _xyz(v: Any) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


def _point(p: Any) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# --- geometry / nav --------------------------------------------------------------------------


def pose_to_ros(m: PoseStamped, _opts: EncodeOptions | None = None) -> dict:
    q = m.orientation
    return {"header": header_to_ros(m.header),
            "pose": {"position": _point(m.position),
                     "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]),
                                     "w": float(q[3])}}}


def pose_from_ros(o: Any, seq: int) -> PoseStamped:
    q = o.pose.orientation
    return PoseStamped(header_from_ros(o.header, seq), _xyz(o.pose.position),
                       (float(q.x), float(q.y), float(q.z), float(q.w)))


def path_to_ros(m: Path, _opts: EncodeOptions) -> dict:
    return {"header": header_to_ros(m.header), "poses": [pose_to_ros(p) for p in m.poses]}


def path_from_ros(o: Any, seq: int) -> Path:
    return Path(header_from_ros(o.header, seq), tuple(pose_from_ros(p, 0) for p in o.poses))


def twist_to_ros(m: CmdVel, _opts: EncodeOptions) -> dict:
    return {"linear": {"x": float(m.linear_x), "y": float(m.linear_y), "z": float(m.linear_z)},
            "angular": {"x": 0.0, "y": 0.0, "z": float(m.angular_z)}}


def twist_from_ros(o: Any, _seq: int) -> CmdVel:
    return CmdVel(float(o.linear.x), float(o.linear.y), float(o.linear.z), float(o.angular.z))


def grid_to_ros(m: OccupancyGrid, _opts: EncodeOptions) -> dict:
    data = np.asarray(m.data)
    if data.size != m.width * m.height:
        raise SensorError(f"OccupancyGrid has {data.size} cells, width*height = "
                          f"{m.width * m.height}")
    cells = data.astype(np.int8, copy=False).ravel()
    origin = {"position": {"x": float(m.origin_xy[0]), "y": float(m.origin_xy[1]), "z": 0.0},
              "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
    return {"header": header_to_ros(m.header),
            "info": {"map_load_time": time_to_ros(m.header.stamp_ns),
                     "resolution": float(m.resolution_m), "width": int(m.width),
                     "height": int(m.height), "origin": origin},
            "data": array.array("b", cells.tobytes())}


def grid_from_ros(o: Any, seq: int) -> OccupancyGrid:
    info = o.info
    data = _readonly(np.asarray(o.data, dtype=np.int8))
    return OccupancyGrid(header_from_ros(o.header, seq), restore_float32(info.resolution),
                         int(info.width), int(info.height),
                         (float(info.origin.position.x), float(info.origin.position.y)), data)


def cells_to_ros(m: GridCells, _opts: EncodeOptions) -> dict:
    cells = np.asarray(m.cells, dtype=float).reshape(-1, 2)
    return {"header": header_to_ros(m.header), "cell_width": float(m.cell_width_m),
            "cell_height": float(m.cell_height_m),
            "cells": [{"x": x, "y": y, "z": 0.0} for x, y in cells.tolist()]}


def cells_from_ros(o: Any, seq: int) -> GridCells:
    cells = np.array([(c.x, c.y) for c in o.cells], dtype=float).reshape(-1, 2)
    return GridCells(header_from_ros(o.header, seq), restore_float32(o.cell_width),
                     restore_float32(o.cell_height), _readonly(cells))


# --- sensors -------------------------------------------------------------------------------


def navdata_to_ros(m: Navdata, _opts: EncodeOptions) -> dict:
    return {"header": header_to_ros(m.header), "roll_rad": m.roll_rad, "pitch_rad": m.pitch_rad,
            "yaw_rad": m.yaw_rad, "vx_mps": m.vx_mps, "vy_mps": m.vy_mps, "vz_mps": m.vz_mps,
            "altitude_m": m.altitude_m, "battery_pct": m.battery_pct, "state": int(m.state),
            "gyro_radps": [float(v) for v in m.gyro_radps],
            "accel_mps2": [float(v) for v in m.accel_mps2]}


def navdata_from_ros(o: Any, seq: int) -> Navdata:
    return Navdata(header_from_ros(o.header, seq), float(o.roll_rad), float(o.pitch_rad),
                   float(o.yaw_rad), float(o.vx_mps), float(o.vy_mps), float(o.vz_mps),
                   float(o.altitude_m), float(o.battery_pct), FlightState(o.state),
                   tuple(float(v) for v in o.gyro_radps), tuple(float(v) for v in o.accel_mps2))


def range_to_ros(m: Altimeter, opts: EncodeOptions) -> dict:
    return {"header": header_to_ros(m.header), "radiation_type": 0,
            "field_of_view": opts.altimeter_fov_rad, "min_range": opts.altimeter_min_range_m,
            "max_range": opts.altimeter_max_range_m, "range": float(m.range_m)}


def range_from_ros(o: Any, seq: int) -> Altimeter:
    return Altimeter(header_from_ros(o.header, seq), restore_float32(o.range))


def image_to_ros(m: Image, opts: EncodeOptions) -> dict:
    """RGB or mono uint8 -> ``sensor_msgs/CompressedImage`` (format ``jpeg`` or ``png``)."""
    img = np.asarray(m.data)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise SensorError(f"Image data must be uint8 (h, w) or (h, w, 3), got {img.dtype} "
                          f"{img.shape}")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if opts.image_format is ImageFormat.PNG:
        ok, buf = cv2.imencode(".png", img)
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, opts.jpeg_quality])
    if not ok:
        raise SensorError(f"OpenCV could not encode a {img.shape} image as {opts.image_format}")
    return {"header": header_to_ros(m.header), "format": str(opts.image_format),
            "data": buf.tobytes()}


def image_from_ros(o: Any, seq: int) -> Image:
    fmt = str(o.format).lower()
    if not any(k in fmt for k in ("jpeg", "jpg", "png")):
        raise RecordingError(f"CompressedImage format {o.format!r} is not jpeg or png")
    img = cv2.imdecode(np.frombuffer(bytes(o.data), np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise RecordingError(f"CompressedImage data does not decode as {o.format!r}")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return Image(header_from_ros(o.header, seq), _readonly(img))


# --- map points ------------------------------------------------------------------------------

_FLOAT32, _FLOAT64, _INT32 = 7, 8, 5  # sensor_msgs/PointField datatypes
_NUMPY_OF = {_FLOAT32: "<f4", _FLOAT64: "<f8", _INT32: "<i4", 6: "<u4", 2: "u1", 1: "i1",
             4: "<u2", 3: "<i2"}


def cloud_to_ros(m: PointCloud, _opts: EncodeOptions) -> dict:
    """Points -> ``PointCloud2`` with x, y, z (float32 if the points are float32, else float64:
    lossless) and, if present, an int32 ``observations`` field."""
    pts = np.asarray(m.points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise SensorError(f"PointCloud.points must be (N, 3), got shape {pts.shape}")
    kind = _FLOAT32 if pts.dtype == np.float32 else _FLOAT64
    names = ["x", "y", "z"]
    dtypes = [_NUMPY_OF[kind]] * 3
    if m.observations is not None:
        obs = np.asarray(m.observations)
        if obs.shape != (len(pts),):
            raise SensorError(f"PointCloud.observations must be ({len(pts)},), got {obs.shape}")
        names.append("observations")
        dtypes.append("<i4")
    rec = np.empty(len(pts), dtype=list(zip(names, dtypes, strict=True)))
    for i, axis in enumerate("xyz"):
        rec[axis] = pts[:, i]
    if m.observations is not None:
        rec["observations"] = obs
    fields = [{"name": n, "offset": rec.dtype.fields[n][1], "count": 1,
               "datatype": _INT32 if n == "observations" else kind} for n in names]
    return {"header": header_to_ros(m.header), "height": 1, "width": len(pts),
            "fields": fields, "is_bigendian": False, "point_step": rec.dtype.itemsize,
            "row_step": rec.dtype.itemsize * len(pts), "data": rec.tobytes(),
            "is_dense": bool(np.isfinite(pts).all())}


def cloud_from_ros(o: Any, seq: int) -> PointCloud:
    if o.is_bigendian:
        raise RecordingError("big-endian PointCloud2 is not supported")
    fields = {f.name: f for f in o.fields}
    if not {"x", "y", "z"} <= fields.keys():
        raise RecordingError(f"PointCloud2 lacks x, y, z fields: {sorted(fields)}")
    try:
        dtype = np.dtype({"names": list(fields), "offsets": [f.offset for f in fields.values()],
                          "formats": [_NUMPY_OF[f.datatype] for f in fields.values()],
                          "itemsize": int(o.point_step)})
    except KeyError as exc:
        raise RecordingError(f"unsupported PointField datatype {exc}") from None
    rec = np.frombuffer(bytes(o.data), dtype=dtype, count=int(o.width) * int(o.height))
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
    obs = rec["observations"].astype(np.int64) if "observations" in fields else None
    return PointCloud(header_from_ros(o.header, seq), _readonly(pts),
                      None if obs is None else _readonly(obs))


# --- thesis / project messages ---------------------------------------------------------------


def strategy_to_ros(m: Strategy, _opts: EncodeOptions) -> dict:
    return {"header": header_to_ros(m.header), "x": float(m.x), "y": float(m.y),
            "z": float(m.z), "yaw": float(m.yaw), "altitude": float(m.altitude),
            "direction": str(Direction(m.direction)), "degree": int(m.degree),
            "rot": str(Rotation(m.rot)), "drone_state": int(DroneState(m.drone_state))}


def strategy_from_ros(o: Any, seq: int) -> Strategy:
    f = restore_float32
    return Strategy(header_from_ros(o.header, seq), DroneState(o.drone_state), f(o.x), f(o.y),
                    f(o.z), f(o.yaw), f(o.altitude), Direction(o.direction), int(o.degree),
                    Rotation(o.rot))


def _jsonable(value: Any) -> Any:
    """JSON fallback for Event detail: numpy and enums as data, anything else as its repr."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, (set, frozenset)):
        return sorted(value, key=repr)
    return repr(value)


def _plain_keys(value: Any) -> Any:
    """JSON object keys must be strings: other keys (enums, tuples...) become ``str(key)``."""
    if isinstance(value, dict):
        return {k if isinstance(k, (str, int, float, bool)) or k is None else str(k):
                _plain_keys(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain_keys(v) for v in value]
    return value


def event_to_ros(m: Event, _opts: EncodeOptions) -> dict:
    detail = json.dumps(_plain_keys(dict(m.detail)), default=_jsonable)
    return {"header": header_to_ros(m.header), "name": str(m.name), "detail_json": detail}


def event_from_ros(o: Any, seq: int) -> Event:
    try:
        detail = json.loads(o.detail_json) if o.detail_json else {}
    except json.JSONDecodeError as exc:
        raise RecordingError(f"Event {o.name!r}: detail_json is not JSON ({exc})") from None
    return Event(header_from_ros(o.header, seq), str(o.name), detail)


def slam_report_to_ros(m: SlamReport, _opts: EncodeOptions) -> dict:
    return {"header": header_to_ros(m.header), "state": m.state.value,
            "quality": m.quality.value, "map_id": int(m.map_id), "tracked": int(m.tracked),
            "has_pose": bool(m.has_pose), "events": [str(e) for e in m.events]}


def slam_report_from_ros(o: Any, seq: int) -> SlamReport:
    return SlamReport(header_from_ros(o.header, seq), SlamState(o.state),
                      TrackingQuality(o.quality), int(o.map_id), int(o.tracked),
                      bool(o.has_pose), tuple(str(e) for e in o.events))


CODECS: tuple[Codec, ...] = (
    Codec(Image, "sensor_msgs/msg/CompressedImage", image_to_ros, image_from_ros),
    Codec(Navdata, "monoexplore_msgs/msg/Navdata", navdata_to_ros, navdata_from_ros),
    Codec(Altimeter, "sensor_msgs/msg/Range", range_to_ros, range_from_ros),
    Codec(CmdVel, "geometry_msgs/msg/Twist", twist_to_ros, twist_from_ros, has_header=False),
    Codec(PoseStamped, "geometry_msgs/msg/PoseStamped", pose_to_ros, pose_from_ros),
    Codec(Path, "nav_msgs/msg/Path", path_to_ros, path_from_ros),
    Codec(PointCloud, "sensor_msgs/msg/PointCloud2", cloud_to_ros, cloud_from_ros),
    Codec(OccupancyGrid, "nav_msgs/msg/OccupancyGrid", grid_to_ros, grid_from_ros),
    Codec(GridCells, "nav_msgs/msg/GridCells", cells_to_ros, cells_from_ros),
    Codec(Strategy, "monoexplore_msgs/msg/Strategy", strategy_to_ros, strategy_from_ros),
    Codec(Event, "monoexplore_msgs/msg/Event", event_to_ros, event_from_ros),
    Codec(SlamReport, "monoexplore_msgs/msg/SlamStatus", slam_report_to_ros,
          slam_report_from_ros),
)
_BY_TYPE = {c.msg_type: c for c in CODECS}
_BY_ROS = {short_name(c.ros_type): c for c in CODECS}


def codec_for_type(msg_type: type) -> Codec:
    try:
        return _BY_TYPE[msg_type]
    except KeyError:
        raise RecordingError(f"no ROS 2 conversion for {msg_type.__name__}; known: "
                             f"{', '.join(t.__name__ for t in _BY_TYPE)}") from None


def codec_for_ros_type(ros_type: str) -> Codec:
    try:
        return _BY_ROS[short_name(ros_type)]
    except KeyError:
        raise RecordingError(f"no conversion from ROS 2 type {ros_type!r}") from None
