"""Control (thesis §5.1.1, tum_ardrone's autopilot): a PID position controller on the
predicted state, the target-reached rule, the autoInit mission step and the altitude check."""

from monoexplore.control.altitude_check import (
    AltitudeCheckResult,
    altitude_check_step,
    check_altitude,
)
from monoexplore.control.autoinit import AutoInit, SlamStatus, StepOutput, StepStatus
from monoexplore.control.config import (
    AltitudeCheckConfig,
    AutoInitConfig,
    ControlConfig,
    PidGains,
    TargetConfig,
)
from monoexplore.control.pid import PidController, Waypoint
from monoexplore.control.target import TARGET_REACHED, TargetReachedRule

__all__ = [
    "TARGET_REACHED",
    "AltitudeCheckConfig",
    "AltitudeCheckResult",
    "AutoInit",
    "AutoInitConfig",
    "ControlConfig",
    "PidController",
    "PidGains",
    "SlamStatus",
    "StepOutput",
    "StepStatus",
    "TargetConfig",
    "TargetReachedRule",
    "Waypoint",
    "altitude_check_step",
    "check_altitude",
]
