"""Control parameters: tum_ardrone's autopilot (``AutopilotParams.cfg``: type, default, range),
its target-reached rule and autoInit, and the thesis's altitude check (§5.3).

Gains act on metres (and radians for yaw) and produce AR.Drone-normalised commands in [-1, 1].
tum_ardrone's yaw gain is per *degree* (Kp_yaw 0.05); here it is per radian (0.05 * 180/pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from monoexplore.control.disturbance import DisturbanceConfig
from monoexplore.fusion.config import ranged, validate_ranges

_PER_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class PidGains:
    """tum_ardrone ``DroneController``: error rotated into the body frame, D on the estimated
    velocity, bounded integral killed at the first crossing of the target."""

    kp_rp: float = ranged(0.5, 0.0, 1.0, "tilt command per metre")
    kd_rp: float = ranged(0.35, 0.0, 1.0, "tilt command per m/s")
    ki_rp: float = ranged(0.0, 0.0, 1.0, "tilt command per metre-second")
    max_rp: float = ranged(1.0, 0.0, 1.0)
    kp_gaz: float = ranged(0.6, 0.0, 1.0, "climb command per metre")
    kd_gaz: float = ranged(0.1, 0.0, 1.0)
    ki_gaz: float = ranged(0.001, 0.0, 1.0)
    rise_factor: float = ranged(2.5, 0.0, 5.0, "positive climb commands are multiplied by this")
    max_gaz_rise: float = ranged(0.8, 0.0, 1.0)
    max_gaz_drop: float = ranged(-0.25, -1.0, 0.0)
    kp_yaw_per_rad: float = ranged(0.05 * _PER_DEG, 0.0, 1.0 * _PER_DEG)
    kd_yaw_per_radps: float = ranged(0.0, 0.0, 1.0 * _PER_DEG)
    max_yaw: float = ranged(1.0, 0.0, 1.0)
    aggressiveness: float = ranged(1.0, 0.0, 5.0, "global multiplier on tilt and yaw commands")
    untracked_factor: float = ranged(0.75, 0.0, 1.0, "multiplier while tracking is not GOOD")
    use_scale_accuracy: bool = True  # tum_ardrone also damps by the scale accuracy (0.5 ... 1)
    integral_limit_rp: float = ranged(0.1, 0.0, 1.0, "bound on |ki_rp * integral|")
    integral_limit_gaz: float = ranged(0.2, 0.0, 1.0, "bound on |ki_gaz * integral|")
    integral_unwind_gain: float = ranged(2.5, 1.0, 10.0, "faster unwinding on sign change")
    integral_kill_after_s: float = ranged(0.1, 0.0, 10.0, "first target crossing kills the I term")

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class TargetConfig:
    """tum_ardrone ``KIFlyTo``: reached when within ``reach_dist_m`` once and then within
    ``stay_within_m`` for ``stay_time_s``; thesis §5.1.1 adds: only while tracking is GOOD."""

    reach_dist_m: float = ranged(0.2, 0.01, 5.0)
    stay_within_m: float = ranged(0.5, 0.01, 10.0)
    stay_time_s: float = ranged(2.0, 0.0, 60.0)
    yaw_tolerance_rad: float = ranged(math.radians(5.0), 0.0, math.pi)
    require_tracking: bool = True

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class AutoInitConfig:
    """tum_ardrone ``autoInit moveMs waitMs riseMs speed`` (good default 500 800 4000 0.5), with
    the climb between the two keyframes measured in metres instead of milliseconds."""

    rise_time_s: float = ranged(4.0, 0.0, 30.0, "hover after take-off")
    first_keyframe_delay_s: float = ranged(1.0, 0.0, 10.0)
    speed: float = ranged(0.5, 0.05, 1.0, "command multiplier (up 0.6x, down 0.3x)")
    init_climb_m: float = ranged(0.6, 0.1, 2.0, "height change between the two keyframes")
    climb_timeout_s: float = ranged(4.0, 0.1, 30.0)
    wait_time_s: float = ranged(0.8, 0.0, 10.0, "hover before the second keyframe")
    second_keyframe_timeout_s: float = ranged(2.5, 0.1, 30.0)
    max_attempts: int = ranged(5, 1, 100)
    scale_move_m: float = ranged(0.6, 0.0, 2.0, "one vertical up/down move for the scale")
    scale_move_tolerance_m: float = ranged(0.1, 0.01, 1.0)
    scale_move_timeout_s: float = ranged(6.0, 0.5, 60.0)
    min_height_m: float = ranged(0.5, 0.1, 5.0)
    max_height_m: float = ranged(2.0, 0.2, 10.0)
    # (ours) before each retry, turn on the spot by this much (0: the same view again)
    retry_turn_rad: float = ranged(math.pi / 2, -math.pi, math.pi, "turn before a retry")
    turn_tolerance_rad: float = ranged(0.15, 0.01, 1.0)
    turn_timeout_s: float = ranged(8.0, 0.5, 60.0)

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class AltitudeCheckConfig:
    """Thesis §5.3: recalibrate when SLAM and altimeter heights differ by more than this."""

    max_difference_m: float = ranged(0.3, 0.01, 5.0)

    def __post_init__(self) -> None:
        validate_ranges(self)


@dataclass(frozen=True)
class ControlConfig:
    pid: PidGains = field(default_factory=PidGains)
    target: TargetConfig = field(default_factory=TargetConfig)
    autoinit: AutoInitConfig = field(default_factory=AutoInitConfig)
    altitude: AltitudeCheckConfig = field(default_factory=AltitudeCheckConfig)
    # (ours, issue 14) a steady force on the hull cancelled by tilt (control/disturbance.py)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
