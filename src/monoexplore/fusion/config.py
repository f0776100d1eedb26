"""Parameters of the state estimator (thesis §3.2, tum_ardrone's filter), as frozen dataclasses.

Every field declares its unit in its name and, through :func:`ranged`, the range it must lie
in; :func:`validate_ranges` (called from each ``__post_init__``) rejects anything outside with
a :class:`~monoexplore.errors.ConfigError` naming the field. Load from YAML/dicts with
:func:`monoexplore.config.from_mapping` (unknown keys are rejected there).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any

from monoexplore.errors import ConfigError

_DEG = math.pi / 180.0


def ranged(default: Any, lo: float, hi: float, doc: str = "") -> Any:
    """A dataclass field with a default and an inclusive valid range ``[lo, hi]``."""
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


def validate_ranges(obj: Any) -> None:
    """Raise ConfigError for the first field of ``obj`` outside its declared range."""
    for f in dataclasses.fields(obj):
        bounds = f.metadata.get("range")
        if bounds is None:
            continue
        values = getattr(obj, f.name)
        for v in values if isinstance(values, tuple) else (values,):
            if not isinstance(v, (int, float)) or not bounds[0] <= v <= bounds[1]:
                name = f"{type(obj).__name__}.{f.name}"
                raise ConfigError(f"{name}={values!r} is outside [{bounds[0]}, {bounds[1]}]")


def param_ranges(cls: type) -> dict[str, tuple[float, float]]:
    """``{field: (lo, hi)}`` of a config class (for GUIs and docs)."""
    return {f.name: f.metadata["range"] for f in dataclasses.fields(cls) if "range" in f.metadata}


@dataclass(frozen=True)
class MotionModelParams:
    """tum_ardrone's command-driven motion model constants c1..c8 (SI units, radians).

    Published defaults 0.58, 17.8, 10, 35 deg, 10, 25 deg/s, 1.4, 1.0 (tum_ardrone
    ``DroneKalmanFilter``); replace them with :func:`monoexplore.fusion.identify.identify`
    fitted to recorded flights.
    """

    c1: float = ranged(0.58, 0.01, 20.0, "1/s: horizontal velocity follows the tilt force")
    c2: float = ranged(17.8, 0.1, 100.0, "m/s per unit tilt force (c1*c2 ~ g)")
    c3: float = ranged(10.0, 0.1, 100.0, "1/s: roll/pitch follow their command")
    c4: float = ranged(35.0 * _DEG, 0.01, 1.5, "rad of tilt per unit command")
    c5: float = ranged(10.0, 0.1, 100.0, "1/s: yaw rate follows its command")
    c6: float = ranged(25.0 * _DEG, 0.01, 10.0, "rad/s of yaw rate per unit command")
    c7: float = ranged(1.4, 0.01, 50.0, "1/s: vertical speed follows the climb command")
    c8: float = ranged(1.0, 0.01, 10.0, "m/s of climb per unit command")
    descent_factor: float = ranged(2.0, 0.1, 10.0, "climb gain multiplier for u_z < 0")
    tilt_command_limit: float = ranged(0.5, 0.05, 1.0, "roll/pitch commands clipped to +-this")

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class ProcessNoise:
    """White-noise intensities driving the model error (per sqrt(second))."""

    accel_xy_mps2: float = ranged(1.5, 1e-4, 100.0)
    accel_z_mps2: float = ranged(1.0, 1e-4, 100.0)
    attitude_rate_radps: float = ranged(0.35, 1e-5, 100.0)
    yaw_accel_radps2: float = ranged(2.0, 1e-5, 1000.0)
    navdata_yaw_drift_rad_per_sqrt_s: float = ranged(0.004, 1e-7, 1.0, "gyro-integration drift")

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class ObservationNoise:
    """Measurement standard deviations (thesis eq. 3.27; tum_ardrone's values where given)."""

    navdata_velocity_mps: float = ranged(0.08, 1e-4, 10.0)
    #: variance multiplier on navdata velocities while SLAM poses are fused (tum: 50)
    navdata_velocity_var_factor_slam: float = ranged(4.0, 1.0, 1000.0)
    navdata_vz_mps: float = ranged(0.2, 1e-4, 10.0)
    navdata_attitude_rad: float = ranged(1.0 * _DEG, 1e-5, 0.5)
    navdata_yaw_rad: float = ranged(1.0 * _DEG, 1e-5, 0.5)
    altimeter_m: float = ranged(0.03, 1e-4, 2.0)
    slam_xy_m: float = ranged(0.05, 1e-4, 5.0)
    slam_z_m: float = ranged(0.05, 1e-4, 5.0)
    slam_rp_rad: float = ranged(3.0 * _DEG, 1e-5, 0.5)
    slam_yaw_rad: float = ranged(3.0 * _DEG, 1e-5, 1.0)

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class DelayConfig:
    """Latencies (tum_ardrone: video ~75 ms after navdata, commands act ~100 ms later).

    Message stamps in monoexplore are *capture* times, so the stamp offsets default to 0; set
    them for a backend that stamps on arrival (the offset is subtracted from the stamp).
    """

    control_delay_ms: float = ranged(100.0, 0.0, 500.0, "a command acts this long after sending")
    video_stamp_offset_ms: float = ranged(0.0, 0.0, 500.0)
    navdata_stamp_offset_ms: float = ranged(0.0, 0.0, 500.0)
    altimeter_stamp_offset_ms: float = ranged(0.0, 0.0, 500.0)
    stream_timeout_ms: float = ranged(400.0, 20.0, 5000.0, "a silent stream stops holding back")
    max_commit_lag_ms: float = ranged(1000.0, 50.0, 10000.0, "older pending data is committed")
    navdata_timeout_ms: float = ranged(250.0, 10.0, 5000.0, "state is stale without navdata")
    max_predict_step_ms: float = ranged(10.0, 0.5, 100.0, "Euler step of the motion model")

    def __post_init__(self) -> None:
        validate_ranges(self)


class Fixpoint(enum.StrEnum):
    """Which map point stays still when the map is rescaled."""

    CURRENT_POSITION = "current_position"
    INIT_POSITION = "init_position"


@dataclass(frozen=True)
class ScaleConfig:
    """Closed-form ML scale estimator (Engel et al. 2012) as tum_ardrone configures it."""

    sigma_slam: float = ranged(0.2, 1e-6, 10.0, "SLAM displacement noise (SLAM units)")
    sigma_metric: float = ranged(0.01, 1e-6, 10.0, "metric displacement noise (m)")
    xy_weight: float = ranged(0.05, 0.0, 10.0, "horizontal components are multiplied by this")
    z_weight: float = ranged(3.0, 0.0, 10.0, "vertical components are multiplied by this")
    min_pair_norm: float = ranged(0.05, 0.0, 10.0, "shorter weighted pairs are dropped")
    outlier_factor: float = ranged(0.2, 0.01, 1.0, "inliers within [f, 1/f] x median")
    min_pairs_for_median: int = ranged(5, 1, 1000)
    interval_min_s: float = ranged(2.0, 0.1, 30.0)
    interval_max_s: float = ranged(3.0, 0.2, 60.0)
    pair_smoothing_frames: int = ranged(5, 1, 100, "interval ends averaged over k frames")
    min_relative_change: float = ranged(0.002, 0.0, 1.0, "smaller scale changes are ignored")
    fixpoint: Fixpoint = Fixpoint.CURRENT_POSITION
    align_min_baseline_m: float = ranged(0.3, 0.01, 10.0, "climb (weighted) before a scale")
    align_window_s: float = ranged(15.0, 0.5, 120.0, "alignment samples kept this long")

    def __post_init__(self) -> None:
        validate_ranges(self)
        if self.interval_max_s <= self.interval_min_s:
            raise ConfigError("ScaleConfig.interval_max_s must exceed interval_min_s")


class VelocityFrame(enum.StrEnum):
    """Frame of navdata ``vx/vy``: the tilted body frame or the yaw-only (heading) frame."""

    BODY = "body"
    HEADING = "heading"


class AltitudeSource(enum.StrEnum):
    ALTIMETER = "altimeter"  # Altimeter messages
    NAVDATA = "navdata"  # Navdata.altitude_m (same sensor; use one, not both)


@dataclass(frozen=True)
class FusionConfig:
    """The whole estimator: EKF (eq. 3.24-3.30), delays, scale, SLAM->map alignment."""

    motion: MotionModelParams = field(default_factory=MotionModelParams)
    process: ProcessNoise = field(default_factory=ProcessNoise)
    noise: ObservationNoise = field(default_factory=ObservationNoise)
    delay: DelayConfig = field(default_factory=DelayConfig)
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    velocity_frame: VelocityFrame = VelocityFrame.HEADING
    use_navdata_vz: bool = False
    altitude_source: AltitudeSource = AltitudeSource.ALTIMETER
    altimeter_jump_m: float = ranged(0.15, 0.01, 2.0, "larger one-step changes are rejected")
    slam_good_frames: int = ranged(3, 1, 100, "consecutive GOOD frames before fusing")
    # (ours, issue 11) SLAM poses are fused only once the map's scale relative 1-sigma is at
    # most this: a first alignment on one pair (1-sigma 0.3, once 3.0) pulled the filter
    # metres off, and the PID holding position on it flew the drone with it
    fuse_max_scale_std: float = ranged(0.1, 1e-6, 1e6, "scale rel. std above it: not fused")
    slam_max_rp_disagreement_rad: float = ranged(20.0 * _DEG, 0.01, math.pi)
    yaw_rebase_rad: float = ranged(10.0 * _DEG, 0.001, math.pi, "navdata yaw jump -> re-init")
    t_body_cam_m: tuple[float, float, float] = ranged((0.0, 0.0, 0.0), -1.0, 1.0)
    # (issue 15) the camera mount's pitch below level (the Tello's: ~12 deg down)
    camera_pitch_down_rad: float = ranged(0.0, -math.pi / 2, math.pi / 2)
    initial_velocity_std_mps: float = ranged(0.05, 1e-4, 10.0)
    initial_attitude_std_rad: float = ranged(0.05, 1e-5, 3.2)
    initial_height_std_m: float = ranged(1.0, 1e-4, 10.0, "before the first altimeter reading")

    def __post_init__(self) -> None:
        validate_ranges(self)
