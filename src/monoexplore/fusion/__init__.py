"""State estimation (thesis §3.2, tum_ardrone): a joint EKF over eq. 3.25's state driven by the
commanded velocities, navdata/altimeter/SLAM observations with delay compensation, the
closed-form ML metric scale, and the SLAM->map alignment.

The facade is :class:`StateEstimator`; the pieces are small modules named after the maths
(``motion_model``, ``observations``, ``ekf``, ``delay``, ``scale``, ``alignment``)."""

from monoexplore.fusion.alignment import Similarity
from monoexplore.fusion.config import FusionConfig, MotionModelParams
from monoexplore.fusion.estimator import StateEstimator
from monoexplore.fusion.types import (
    EstimatorMode,
    FilterState,
    FusionEvent,
    S,
    SlamObservation,
    TrackingQuality,
)

__all__ = [
    "EstimatorMode",
    "FilterState",
    "FusionConfig",
    "FusionEvent",
    "MotionModelParams",
    "S",
    "Similarity",
    "SlamObservation",
    "StateEstimator",
    "TrackingQuality",
]
