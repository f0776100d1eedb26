"""Hand-made FilterStates for the control unit tests."""

from __future__ import annotations

import numpy as np

from monoexplore.fusion.types import (
    PUBLIC_DIM,
    EstimatorMode,
    FilterState,
    S,
    TrackingQuality,
)


def make_state(pos=(0.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), yaw=0.0, yaw_rate=0.0, *, t_ns=0,
               good=True, scale_accuracy=1.0, stale=False, altimeter=None, ground=0.0,
               slam_z=None) -> FilterState:
    x = np.zeros(PUBLIC_DIM)
    x[0:3], x[3:6], x[S.YAW], x[S.YAW_RATE] = pos, vel, yaw, yaw_rate
    return FilterState(
        stamp_ns=t_ns, x=x, P=np.eye(PUBLIC_DIM) * 1e-4,
        mode=EstimatorMode.VISUAL if good else EstimatorMode.DEAD_RECKONING,
        tracking=TrackingQuality.GOOD if good else TrackingQuality.LOST,
        scale=1.0, scale_accuracy=scale_accuracy, scale_std=0.01, ground_elevation_m=ground,
        altimeter_range_m=altimeter, slam_height_m=slam_z, stale=stale)
