"""Typed inputs and outputs of the estimator: the SLAM per-frame result it consumes, the filter
state it publishes (tum_ardrone's ``filter_state``: pose, velocity, scale, tracking quality) and
the names of the events it emits."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from monoexplore.errors import SensorError
from monoexplore.geometry.transforms import rpy_to_quat
from monoexplore.messages import Header, PoseStamped, TrackingQuality  # one definition


class S(enum.IntEnum):
    """Indices of the EKF state vector: thesis eq. 3.25 (map frame, SI units), plus one
    nuisance state -- the offset of the drifting navdata yaw from the map yaw -- that makes
    navdata yaw an honest observation (``yaw_nav = yaw + offset + noise``, offset a random
    walk). Published states (:class:`FilterState`) carry only the first ten."""

    X = 0
    Y = 1
    Z = 2
    VX = 3
    VY = 4
    VZ = 5
    ROLL = 6
    PITCH = 7
    YAW = 8
    YAW_RATE = 9
    NAV_YAW_OFFSET = 10


STATE_DIM = len(S)
PUBLIC_DIM = 10  # eq. 3.25
POS = slice(S.X, S.Z + 1)
VEL = slice(S.VX, S.VZ + 1)
ATT = slice(S.ROLL, S.YAW + 1)


@dataclass(frozen=True, slots=True)
class SlamObservation:
    """One tracked frame from the SLAM: camera pose in the SLAM's own frame and scale.

    ``T_slam_cam`` maps camera-optical coordinates to SLAM coordinates; ``stamp_ns`` is the
    image's capture time; ``map_id`` changes whenever the SLAM starts a new map (new frame and
    scale), which makes the estimator re-align.
    """

    stamp_ns: int
    T_slam_cam: np.ndarray
    quality: TrackingQuality
    map_id: int = 0

    def __post_init__(self) -> None:
        T = np.asarray(self.T_slam_cam)
        if T.shape != (4, 4):
            raise SensorError(f"SlamObservation.T_slam_cam must be 4x4, got shape {T.shape}")
        if not isinstance(self.quality, TrackingQuality):
            raise SensorError(f"SlamObservation.quality must be a TrackingQuality, got "
                              f"{self.quality!r}")
        if not isinstance(self.stamp_ns, (int, np.integer)):
            raise SensorError(f"SlamObservation.stamp_ns must be integer ns, got "
                              f"{self.stamp_ns!r}")

    @classmethod
    def from_track(cls, stamp_ns: int, T_slam_cam: np.ndarray | None,
                   quality: TrackingQuality, map_id: int = 0) -> SlamObservation:
        """From a tracker's result (``/slam/status``); no pose yet (``None``, before the map
        exists) is a LOST frame."""
        if T_slam_cam is None:
            return cls(int(stamp_ns), np.eye(4), TrackingQuality.LOST, map_id)
        return cls(int(stamp_ns), np.asarray(T_slam_cam, dtype=float), quality, map_id)


class EstimatorMode(enum.Enum):
    UNINITIALISED = "uninitialised"  # no navdata yet
    DEAD_RECKONING = "dead_reckoning"  # navdata + altimeter only
    VISUAL = "visual"  # SLAM poses are being fused


class FusionEvent(enum.StrEnum):
    """``Event.name`` values the estimator emits (``Event.detail`` documented in docs/fusion)."""

    ALIGNED = "slam_aligned"
    RESCALE = "rescale"
    VISION_LOST = "vision_lost"
    VISION_REGAINED = "vision_regained"
    DEAD_RECKONING = "dead_reckoning"
    MAP_RESET = "slam_map_reset"
    ALTIMETER_JUMP = "altimeter_jump"
    HEIGHT_RECALIBRATED = "height_recalibrated"
    RELOCATED = "pose_relocated"  # (issue 11) x, y moved to where the navdata odometry says


@dataclass(frozen=True)
class FilterState:
    """The estimate at ``stamp_ns`` (map frame): mean ``x`` (eq. 3.25 order, see :class:`S`),
    covariance ``P``, and the bookkeeping a controller or planner needs."""

    stamp_ns: int
    x: np.ndarray
    P: np.ndarray
    mode: EstimatorMode
    tracking: TrackingQuality
    scale: float | None  # metres per SLAM unit; None until aligned
    scale_accuracy: float  # tum_ardrone's 0.5 ... 1 confidence
    scale_std: float | None  # relative 1-sigma of the scale (Fisher information)
    ground_elevation_m: float  # height of the surface under the drone above the take-off floor
    altimeter_range_m: float | None  # last valid ultrasound reading
    slam_height_m: float | None = None  # z of the last GOOD SLAM pose (map frame)
    stale: bool = False  # no navdata for too long: controllers must hover

    def __post_init__(self) -> None:  # publish eq. 3.25's ten states only
        object.__setattr__(self, "x", np.asarray(self.x)[:PUBLIC_DIM])
        object.__setattr__(self, "P", np.asarray(self.P)[:PUBLIC_DIM, :PUBLIC_DIM])

    @property
    def position(self) -> np.ndarray:
        return self.x[POS]

    @property
    def velocity(self) -> np.ndarray:
        return self.x[VEL]

    @property
    def roll(self) -> float:
        return float(self.x[S.ROLL])

    @property
    def pitch(self) -> float:
        return float(self.x[S.PITCH])

    @property
    def yaw(self) -> float:
        return float(self.x[S.YAW])

    @property
    def yaw_rate(self) -> float:
        return float(self.x[S.YAW_RATE])

    @property
    def tracking_good(self) -> bool:
        return self.tracking is TrackingQuality.GOOD and self.mode is EstimatorMode.VISUAL

    def to_pose_stamped(self, seq: int = 0) -> PoseStamped:
        q = rpy_to_quat(self.roll, self.pitch, self.yaw)
        p = self.position
        return PoseStamped(Header(seq, self.stamp_ns, "map"), (float(p[0]), float(p[1]),
                                                              float(p[2])), q)
