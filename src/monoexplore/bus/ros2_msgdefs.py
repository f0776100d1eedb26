"""ROS 2 message definitions (``.msg`` text) for every type the recorder writes.

Standard types are copied field-for-field from ROS 2 Humble (comments dropped, every complex type
fully qualified). ``monoexplore_msgs`` are ours: ``Strategy`` is the thesis's message (§5.3.2,
DESIGN §3), ``Navdata`` mirrors :class:`monoexplore.messages.Navdata`, ``Event`` carries its
``detail`` dict as JSON, ``SlamStatus`` is :class:`monoexplore.messages.SlamReport`.
:func:`concatenated_msgdef` emits the text the way ``ros2 bag record`` does (the type, then
each dependency after an ``=``-line and ``MSG: pkg/Type``), which is what ``mcap-ros2-support``,
``rosbags`` and Foxglove parse.
"""

from __future__ import annotations

import re

from monoexplore.bus.errors import RecordingError

MSGDEFS: dict[str, str] = {
    "builtin_interfaces/Time": """
int32 sec
uint32 nanosec
""",
    "std_msgs/Header": """
builtin_interfaces/Time stamp
string frame_id
""",
    "geometry_msgs/Point": """
float64 x
float64 y
float64 z
""",
    "geometry_msgs/Quaternion": """
float64 x 0
float64 y 0
float64 z 0
float64 w 1
""",
    "geometry_msgs/Pose": """
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
""",
    "geometry_msgs/PoseStamped": """
std_msgs/Header header
geometry_msgs/Pose pose
""",
    "geometry_msgs/Vector3": """
float64 x
float64 y
float64 z
""",
    "geometry_msgs/Twist": """
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
""",
    "nav_msgs/Path": """
std_msgs/Header header
geometry_msgs/PoseStamped[] poses
""",
    "nav_msgs/MapMetaData": """
builtin_interfaces/Time map_load_time
float32 resolution
uint32 width
uint32 height
geometry_msgs/Pose origin
""",
    "nav_msgs/OccupancyGrid": """
std_msgs/Header header
nav_msgs/MapMetaData info
int8[] data
""",
    "nav_msgs/GridCells": """
std_msgs/Header header
float32 cell_width
float32 cell_height
geometry_msgs/Point[] cells
""",
    "sensor_msgs/PointField": """
uint8 INT8=1
uint8 UINT8=2
uint8 INT16=3
uint8 UINT16=4
uint8 INT32=5
uint8 UINT32=6
uint8 FLOAT32=7
uint8 FLOAT64=8
string name
uint32 offset
uint8 datatype
uint32 count
""",
    "sensor_msgs/PointCloud2": """
std_msgs/Header header
uint32 height
uint32 width
sensor_msgs/PointField[] fields
bool is_bigendian
uint32 point_step
uint32 row_step
uint8[] data
bool is_dense
""",
    "sensor_msgs/CompressedImage": """
std_msgs/Header header
string format
uint8[] data
""",
    "sensor_msgs/Range": """
uint8 ULTRASOUND=0
uint8 INFRARED=1
std_msgs/Header header
uint8 radiation_type
float32 field_of_view
float32 min_range
float32 max_range
float32 range
""",
    "monoexplore_msgs/Navdata": """
# AR.Drone navdata (monoexplore.messages.Navdata): SI units, body frame x forward, y left, z up
uint8 LANDED=0
uint8 TAKING_OFF=1
uint8 FLYING=2
uint8 HOVERING=3
uint8 LANDING=4
uint8 EMERGENCY=5
uint8 CRASHED=6
std_msgs/Header header
float64 roll_rad
float64 pitch_rad
float64 yaw_rad
float64 vx_mps
float64 vy_mps
float64 vz_mps
float64 altitude_m
float64 battery_pct
uint8 state
float64[3] gyro_radps
float64[3] accel_mps2
""",
    "monoexplore_msgs/Strategy": """
# The thesis's Strategy message (section 5.3.2): the exploration manager's exchange
uint32 DRONE_HOVERING=0
uint32 DRONE_MOVING=1
uint32 DRONE_AVOIDING=2
uint32 SENDING_ACTION=3
std_msgs/Header header
float32 x
float32 y
float32 z
float32 yaw
float32 altitude
string direction
int32 degree
string rot
uint32 drone_state
""",
    "monoexplore_msgs/Event": """
# A named, time-stamped event; detail_json is the detail dict as a JSON object
std_msgs/Header header
string name
string detail_json
""",
    "monoexplore_msgs/SlamStatus": """
# One per tracked frame from the SLAM (/slam/status); the frame's pose is on /slam/pose
# with the same stamp. state: initialising | tracking | lost; quality: good | poor | lost
std_msgs/Header header
string state
string quality
int32 map_id
int32 tracked
bool has_pose
string[] events
""",
}

_SEPARATOR = "=" * 80
_FIELD_TYPE = re.compile(r"^\s*([A-Za-z0-9_]+/[A-Za-z0-9_]+)(?:\[[^\]]*\])?\s+\w+")


def short_name(ros_type: str) -> str:
    """``sensor_msgs/msg/Range`` -> ``sensor_msgs/Range`` (the key of :data:`MSGDEFS`)."""
    parts = ros_type.split("/")
    return f"{parts[0]}/{parts[-1]}"


def full_name(ros_type: str) -> str:
    """``sensor_msgs/Range`` -> ``sensor_msgs/msg/Range`` (the schema name rosbag2 writes)."""
    pkg, name = short_name(ros_type).split("/")
    return f"{pkg}/msg/{name}"


def dependencies(ros_type: str) -> list[str]:
    """Every complex type ``ros_type`` uses, transitively, depth first, each once."""
    out: list[str] = []

    def visit(name: str) -> None:
        for line in _definition(name).splitlines():
            m = _FIELD_TYPE.match(line)
            if m and m.group(1) not in out:
                out.append(m.group(1))
                visit(m.group(1))

    visit(short_name(ros_type))
    return out


def concatenated_msgdef(ros_type: str) -> str:
    """The full ``ros2msg`` schema text of ``ros_type``, dependencies appended."""
    parts = [_definition(short_name(ros_type)).strip()]
    for dep in dependencies(ros_type):
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{_definition(dep).strip()}")
    return "\n".join(parts) + "\n"


def _definition(name: str) -> str:
    try:
        return MSGDEFS[name]
    except KeyError:
        raise RecordingError(f"no ROS 2 message definition for {name!r}") from None
