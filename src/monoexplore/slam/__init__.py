"""Monocular keyframe SLAM, PTAM-style (thesis §3.1): the ``slam`` core.

It sees only images, their stamps and the camera calibration (and optionally a pose prediction
from the filter); never the simulator or ground truth. Entry point: :class:`Slam`.
"""

from monoexplore.slam.config import KeyframePolicy, SlamConfig
from monoexplore.slam.system import Slam
from monoexplore.slam.types import (
    MapSnapshot,
    SlamEvent,
    SlamState,
    TrackingQuality,
    TrackResult,
)

__all__ = [
    "KeyframePolicy",
    "MapSnapshot",
    "Slam",
    "SlamConfig",
    "SlamEvent",
    "SlamState",
    "TrackResult",
    "TrackingQuality",
]
