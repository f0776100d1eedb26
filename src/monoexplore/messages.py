"""Typed, immutable messages between components (DESIGN.md §3).

Named after their ROS 2 counterparts so that recording maps 1:1. Every message carries a
:class:`Header`: ``seq``, ``stamp_ns`` (integer nanoseconds of the *capture* time, from the
injected clock) and ``frame_id``. Array fields are NumPy arrays that must not be mutated.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from monoexplore.clock import ns_to_s


@dataclass(frozen=True, slots=True)
class Header:
    seq: int
    stamp_ns: int
    frame_id: str

    @property
    def stamp(self) -> float:
        """Stamp in seconds (DESIGN §3 names it ``stamp``)."""
        return ns_to_s(self.stamp_ns)


# --- sensor data -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Image:
    """A camera frame as the drone delivers it: distorted uint8, ``(h, w)`` or ``(h, w, 3)`` RGB."""

    header: Header
    data: np.ndarray

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])


class FlightState(enum.IntEnum):
    """The drone's own flight state, as AR.Drone navdata reports it."""

    LANDED = 0
    TAKING_OFF = 1
    FLYING = 2
    HOVERING = 3
    LANDING = 4
    EMERGENCY = 5
    CRASHED = 6


@dataclass(frozen=True, slots=True)
class Navdata:
    """AR.Drone navdata: attitude, body-frame velocities (bottom optical flow), altitude, battery.

    Angles in radians; ``yaw_rad`` drifts slowly (magnetometer-free gyro integration).
    ``vx_mps``/``vy_mps`` are the velocity over the ground in the *heading* frame (body x
    forward, y left, levelled: rotated by yaw only), as the AR.Drone reports them.
    ``altitude_m`` is the ultrasound reading also published as :class:`Altimeter`.
    """

    header: Header
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    vz_mps: float
    altitude_m: float
    battery_pct: float
    state: FlightState
    gyro_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Altimeter:
    """Ultrasound range to whatever surface is directly below (0-6 m); NaN = no echo."""

    header: Header
    range_m: float


@dataclass(frozen=True, slots=True)
class CmdVel:
    """``geometry_msgs/Twist`` semantics, AR.Drone normalised: every axis in [-1, 1].

    ``linear_x`` forward tilt, ``linear_y`` leftward tilt, ``linear_z`` climb rate,
    ``angular_z`` yaw rate (positive = counter-clockwise). All zeros = the AR.Drone's
    auto-hover mode (holds zero ground velocity with its bottom camera).
    """

    linear_x: float = 0.0
    linear_y: float = 0.0
    linear_z: float = 0.0
    angular_z: float = 0.0

    def clipped(self) -> CmdVel:
        c = np.clip([self.linear_x, self.linear_y, self.linear_z, self.angular_z], -1.0, 1.0)
        return CmdVel(*(float(v) for v in c))

    def is_hover(self) -> bool:
        return not (self.linear_x or self.linear_y or self.linear_z or self.angular_z)


# --- estimates and maps ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PoseStamped:
    """``geometry_msgs/PoseStamped``: position (m) and orientation quaternion (x, y, z, w)."""

    header: Header
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Path:
    header: Header
    poses: tuple[PoseStamped, ...]


@dataclass(frozen=True, slots=True)
class PointCloud:
    """Map points: ``points`` (N, 3) float, optional per-point ``observations`` (N,) int."""

    header: Header
    points: np.ndarray
    observations: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class OccupancyGrid:
    """``nav_msgs/OccupancyGrid``: int8 values 0-100, -1 unknown, row-major (row = y).

    ``origin_xy`` is the map-frame position of cell (0, 0)'s corner, ``resolution_m`` the cell size.
    """

    header: Header
    resolution_m: float
    width: int
    height: int
    origin_xy: tuple[float, float]
    data: np.ndarray


@dataclass(frozen=True, slots=True)
class GridCells:
    header: Header
    cell_width_m: float
    cell_height_m: float
    cells: np.ndarray  # (N, 2) cell centres, map frame


class DroneState(enum.IntEnum):
    """The thesis's ``Strategy.drone_state`` values (DESIGN §3)."""

    DRONE_HOVERING = 0
    DRONE_MOVING = 1
    DRONE_AVOIDING = 2
    SENDING_ACTION = 3


class Direction(enum.StrEnum):
    FORWARD = "FORWARD"
    BACKWARD = "BACKWARD"
    SHIFT = "SHIFT"


class Rotation(enum.StrEnum):
    CLOCKWISE = "CLOCKWISE"
    ANTICLOCKWISE = "ANTICLOCKWISE"


@dataclass(frozen=True, slots=True)
class Strategy:
    """The thesis's custom ``Strategy`` message (§5.3.2): the planner's decision."""

    header: Header
    drone_state: DroneState
    x: float
    y: float
    z: float
    yaw: float
    altitude: float
    direction: Direction
    degree: int
    rot: Rotation


class TrackingQuality(enum.Enum):
    """Per-frame SLAM tracking quality from the found/attempted ratio (PTAM, tum_ardrone:
    good above 0.3, lost below 0.15). One definition for the SLAM, the filter and the bus."""

    GOOD = "good"
    POOR = "poor"
    LOST = "lost"


class SlamState(enum.Enum):
    """The SLAM tracker's own state."""

    INITIALISING = "initialising"  # no map yet: two-view initialisation running
    TRACKING = "tracking"
    LOST = "lost"  # relocalisation running every frame


@dataclass(frozen=True, slots=True)
class SlamReport:
    """``/slam/status``, one per tracked frame (issue 12: typed, was a string-keyed dict).

    ``header.stamp_ns`` is the frame's capture time; the frame's pose, when it has one, is on
    ``/slam/pose`` with the same stamp. ``map_id`` changes whenever the SLAM starts a new map
    (new frame and scale); ``tracked`` counts the patches found; ``events`` are the SLAM's own
    event names in this frame (``initialised``, ``lost``, ``relocalised``...)."""

    header: Header
    state: SlamState
    quality: TrackingQuality
    map_id: int
    tracked: int
    has_pose: bool
    events: tuple[str, ...] = ()

    @property
    def good(self) -> bool:
        """Tracking, and this frame tracked well: the only frames the mission trusts."""
        return self.quality is TrackingQuality.GOOD and self.state is SlamState.TRACKING

    @classmethod
    def from_legacy(cls, e: Event) -> SlamReport:
        """A recording made before the type existed carried it as an ``Event`` named
        ``slam_track`` with the same fields in its ``detail``."""
        d = e.detail
        return cls(e.header, SlamState(d["state"]), TrackingQuality(d["quality"]),
                   int(d.get("map_id", 0)), int(d.get("tracked", 0)), bool(d["has_pose"]),
                   tuple(str(x) for x in d.get("events", ())))


@dataclass(frozen=True, slots=True)
class Event:
    """A named, time-stamped event (tracking lost, rescale, target reached, collision...)."""

    header: Header
    name: str
    detail: dict = field(default_factory=dict)
