"""When does a tracked frame become a keyframe (thesis §3.1.1 and §5.1.1)?

Both policies need good tracking (checked by the caller) and use PTAM's depth-dependent
distance: a candidate is "far" from a keyframe when the camera centres are more than
``kf_min_distance_depth_frac`` x the mean scene depth apart.

* ``ptam``: a new keyframe when the candidate is far from *every* keyframe.
* ``orientation`` (the thesis): compare only with keyframes whose viewing direction is within
  +-``kf_orientation_window_deg``; if none looks that way, or all of them are far, take it --
  so keyframes at new orientations are kept even close to old ones.
"""

from __future__ import annotations

import numpy as np

from monoexplore.slam.config import KeyframePolicy
from monoexplore.slam.se3 import camera_centre, optical_axis


def centre_distances(T_cw: np.ndarray, kf_poses: np.ndarray) -> np.ndarray:
    """Distances (K,) from the candidate's camera centre to each keyframe's."""
    C = camera_centre(T_cw)
    Ck = -np.einsum("kji,kj->ki", kf_poses[:, :3, :3], kf_poses[:, :3, 3])
    return np.linalg.norm(Ck - C, axis=1)


def axis_angles(T_cw: np.ndarray, kf_poses: np.ndarray) -> np.ndarray:
    """Angles (K,) between the candidate's optical axis and each keyframe's, radians."""
    cos = kf_poses[:, 2, :3] @ optical_axis(T_cw)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def need_keyframe(
    policy: KeyframePolicy,
    T_cw: np.ndarray,
    kf_poses: np.ndarray,
    mean_depth: float,
    min_distance_depth_frac: float,
    orientation_window_deg: float = 30.0,
) -> bool:
    """The keyframe rule; ``kf_poses`` (K, 4, 4) are the existing keyframes' T_cw."""
    if len(kf_poses) == 0:
        return True
    far = centre_distances(T_cw, kf_poses) > min_distance_depth_frac * max(mean_depth, 1e-9)
    if policy is KeyframePolicy.PTAM:
        return bool(far.all())
    similar = axis_angles(T_cw, kf_poses) <= np.deg2rad(orientation_window_deg)
    return bool(far[similar].all())  # vacuously true when no keyframe looks this way


def nearest_keyframes(T_cw: np.ndarray, kf_poses: np.ndarray, mean_depth: float,
                      k: int) -> np.ndarray:
    """Indices of the ``k`` keyframes closest in position and viewing direction (PTAM's
    "nearest keyframes": distance in depths plus the axis angle in radians)."""
    if len(kf_poses) == 0:
        return np.zeros(0, int)
    score = centre_distances(T_cw, kf_poses) / max(mean_depth, 1e-9) + axis_angles(T_cw, kf_poses)
    return np.argsort(score)[:k]
