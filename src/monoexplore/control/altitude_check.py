"""Altitude check before each planning step (thesis §5.3): compare the SLAM height with the
altimeter's; if they differ by more than ``max_difference_m`` (0.3 m), recalibrate.

The altimeter measures the range to whatever is below, so its height above the take-off floor
is ``range + ground elevation`` (the fusion tracks the elevation through desk-edge jumps).
"""

from __future__ import annotations

from dataclasses import dataclass

from monoexplore.control.config import AltitudeCheckConfig
from monoexplore.fusion.estimator import StateEstimator
from monoexplore.fusion.types import FilterState
from monoexplore.messages import Event


@dataclass(frozen=True)
class AltitudeCheckResult:
    ok: bool
    difference_m: float | None  # SLAM (or filter) height - altimeter height
    altimeter_height_m: float | None


def altimeter_height(state: FilterState) -> float | None:
    """Height above the take-off floor according to the ultrasound altimeter."""
    if state.altimeter_range_m is None:
        return None
    return state.altimeter_range_m + state.ground_elevation_m


def check_altitude(state: FilterState, cfg: AltitudeCheckConfig | None = None
                   ) -> AltitudeCheckResult:
    """The thesis's test. Uses the SLAM height when there is one, else the filter's."""
    cfg = cfg or AltitudeCheckConfig()
    h_alt = altimeter_height(state)
    if h_alt is None:
        return AltitudeCheckResult(True, None, None)  # no echo: nothing to compare with
    h = state.slam_height_m if state.slam_height_m is not None else float(state.position[2])
    diff = h - h_alt
    return AltitudeCheckResult(abs(diff) <= cfg.max_difference_m, diff, h_alt)


def altitude_check_step(estimator: StateEstimator, now_ns: int,
                        cfg: AltitudeCheckConfig | None = None) -> list[Event]:
    """Run the check on the current estimate and recalibrate if it fails (returns the event)."""
    result = check_altitude(estimator.current_state(now_ns), cfg)
    if result.ok or result.altimeter_height_m is None:
        return []
    return estimator.recalibrate_height(result.altimeter_height_m, now_ns)
