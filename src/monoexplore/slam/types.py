"""What the SLAM core hands out: one :class:`TrackResult` per frame, a :class:`MapSnapshot` on
demand. Poses are ``T_world_cam`` (4x4, camera optical frame -> SLAM world frame, map units)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

# one definition, on the bus too (issue 12: /slam/status is typed)
from monoexplore.messages import SlamState, TrackingQuality

__all__ = ["MapSnapshot", "SlamEvent", "SlamState", "TrackResult", "TrackingQuality"]


class SlamEvent(enum.StrEnum):
    INITIALISED = "initialised"
    KEYFRAME_ADDED = "keyframe_added"
    LOST = "lost"  # tracking lost (one event per loss)
    RELOCALISED = "relocalised"  # recovered after a loss, in the same map
    REINITIALISED = "reinitialised"  # lost too long: a new map (new map_id, frame and scale)
    FRAME_REJECTED = "frame_rejected"  # blank / featureless frame not used at all


@dataclass(frozen=True)
class TrackResult:
    stamp_ns: int
    T_world_cam: np.ndarray | None  # None until the map exists
    quality: TrackingQuality
    state: SlamState
    tracked: int  # patches found (inliers of the pose refinement)
    attempted: int  # patches searched in the fine stage
    events: tuple[SlamEvent, ...] = ()
    map_version: int = 0  # changes whenever the map changes
    map_id: int = 0  # changes when a new map (new frame and scale) is started
    # (issue 11) the map points measured in this frame (pose-refinement inliers), SLAM frame:
    # each is a line of sight from the camera, the only rays that prove free space
    seen_xyz: np.ndarray | None = None

    @property
    def ratio(self) -> float:
        return self.tracked / self.attempted if self.attempted else 0.0


@dataclass(frozen=True)
class MapSnapshot:
    """The map for the exploration manager: points with how often and by whom they were seen.

    ``obs_point_index`` / ``obs_keyframe_id`` list every (point, keyframe) observation, so
    "which keyframes saw point i" is ``obs_keyframe_id[obs_point_index == i]``.
    """

    version: int
    point_ids: np.ndarray  # (N,) int
    points: np.ndarray  # (N, 3) SLAM world frame
    n_obs: np.ndarray  # (N,) number of keyframes that observe each point
    source_keyframe: np.ndarray  # (N,) id of the keyframe the point was created in
    keyframe_ids: np.ndarray  # (K,)
    keyframe_stamps_ns: np.ndarray  # (K,)
    keyframe_poses: np.ndarray  # (K, 4, 4) T_world_cam
    obs_point_index: np.ndarray  # (M,) index into points
    obs_keyframe_id: np.ndarray  # (M,)

    @property
    def n_points(self) -> int:
        return len(self.point_ids)

    @property
    def n_keyframes(self) -> int:
        return len(self.keyframe_ids)
