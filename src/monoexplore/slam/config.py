"""Parameters of the monocular keyframe SLAM (thesis §3.1, PTAM and tum_ardrone defaults).

One frozen dataclass, loaded with :func:`monoexplore.config.from_mapping`. Distances in the SLAM
map are in *map units* (the scale is arbitrary until the fusion layer estimates it), so every
distance threshold here is relative to the mean scene depth; pixel quantities are level-0
pixels of the undistorted image unless named otherwise.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from monoexplore.errors import ConfigError


class KeyframePolicy(enum.StrEnum):
    """Which keyframes a candidate is compared with (thesis §5.1.1)."""

    PTAM = "ptam"  # the original: far enough from *every* keyframe
    ORIENTATION = "orientation"  # the thesis: only keyframes looking within +-30 deg


@dataclass(frozen=True)
class SlamConfig:
    # --- image pyramid and features (§3.1.1) ---
    pyramid_levels: int = 4
    fast_threshold: int = 8
    shi_tomasi_min_score: float = 20.0  # min eigenvalue of the mean structure tensor, grey^2
    feature_cell_px: int = 20  # one corner per cell and level (spread over the image)
    max_corners_per_level: int = 500

    # --- two-view ("stereo") initialisation ---
    init_min_tracks: int = 80
    init_min_parallax_deg: float = 1.5  # median rotation-compensated ray angle
    init_ransac_threshold_px: float = 1.0
    init_min_inlier_ratio: float = 0.7
    init_min_points: int = 60
    init_baseline_units: float = 0.1  # PTAM's assumption; a known baseline overrides it
    init_max_frames: int = 90  # restart from a new first keyframe after this many frames

    # --- tracking (eq. 3.23) ---
    motion_decay: float = 0.9  # PTAM's decaying velocity model
    use_rotation_estimator: bool = True  # PTAM's small-blurry-image rotation guess
    rotation_estimator_min_response: float = 0.05
    patch_size_px: int = 8
    coarse_points: int = 50
    coarse_min_points: int = 10
    coarse_full_pose_points: int = 45  # fewer coarse matches update the rotation only
    coarse_level: int = 2  # coarse search at this pyramid level (or coarser)
    coarse_search_radius_px: int = 4  # exhaustive radius at the coarse level (level pixels)
    fine_max_points: int = 600
    min_ncc: float = 0.75  # a patch match below this is "not found"
    tukey_c: float = 4.685  # Tukey biweight constant, in robust sigmas
    min_sigma_px: float = 0.7  # floor of the robust scale (level-0 px)
    irls_iterations: int = 10
    max_view_angle_deg: float = 60.0  # skip points seen from too different a direction
    quality_lost: float = 0.15  # tum_ardrone: LOST below, GOOD above quality_good
    quality_good: float = 0.3
    min_tracked_good: int = 30
    min_tracked_poor: int = 12
    max_prediction_disagreement_deg: float = 20.0  # vs an external prediction (tum_ardrone)
    lost_after_bad_frames: int = 3
    min_image_std: float = 3.0  # a flatter frame (black, blank) is rejected outright
    # (ours, issue 11) a dark frame is brightened by a global gain (NCC patch matching does
    # not care; the Shi-Tomasi score grows with its square) up to this mean grey level, at
    # most by exposure_max_gain; a frame at least this bright is left as it is
    exposure_target_mean: float = 50.0
    exposure_max_gain: float = 3.0

    # --- keyframes (§5.1.1) ---
    keyframe_policy: KeyframePolicy = KeyframePolicy.ORIENTATION
    kf_orientation_window_deg: float = 10.0  # the thesis says 30: see docs/slam.md
    kf_min_distance_depth_frac: float = 0.075  # distance / mean scene depth (tum_ardrone)
    kf_min_interval_s: float = 0.2
    max_keyframes: int = 200
    mapper_queue_max: int = 2  # back-pressure: no new keyframe while the mapper is this busy

    # --- mapping: triangulation, culling, bundle adjustment (eq. 3.22) ---
    epipolar_max_dist_px: float = 1.5
    epipolar_min_ncc: float = 0.85
    epipolar_depth_range: tuple[float, float] = (0.3, 3.0)  # times the keyframe's mean depth
    min_triangulation_angle_deg: float = 0.5
    max_new_points_per_kf: int = 400
    local_ba_keyframes: int = 5  # the new keyframe and its 4 nearest (PTAM)
    ba_max_nfev: int = 30
    ba_robust_c: float = 3.0  # Tukey constant of the bundle adjustment, in measurement sigmas
    cull_min_attempts: int = 15
    cull_min_found_ratio: float = 0.3
    inline_global_ba_every_kf: int = 5

    # --- relocalisation ---
    sbi_size_px: tuple[int, int] = (64, 36)  # small blurred image (w, h)
    sbi_blur_sigma_px: float = 2.0
    reloc_candidates: int = 2  # keyframes tried per lost frame
    reloc_max_points: int = 300  # points followed from a candidate keyframe
    reinit_after_lost_s: float | None = 1.0  # then also try a new map; None: never
    max_maps: int = 5  # the active map and earlier ones kept for relocalisation
    ba_worker_process: bool = True  # threaded mapper: bundle adjustment in a worker process
    reloc_min_inliers: int = 20

    def __post_init__(self) -> None:
        checks = [
            (self.pyramid_levels >= 2, "pyramid_levels must be >= 2"),
            (0 <= self.coarse_level < self.pyramid_levels, "coarse_level outside the pyramid"),
            (0.0 < self.quality_lost < self.quality_good <= 1.0,
             "need 0 < quality_lost < quality_good <= 1"),
            (self.patch_size_px >= 4 and self.patch_size_px % 2 == 0,
             "patch_size_px must be even and >= 4"),
            (self.init_baseline_units > 0, "init_baseline_units must be positive"),
            (self.kf_min_distance_depth_frac > 0, "kf_min_distance_depth_frac must be positive"),
            (0 < self.kf_orientation_window_deg <= 180, "kf_orientation_window_deg out of range"),
            (self.epipolar_depth_range[0] < self.epipolar_depth_range[1],
             "epipolar_depth_range must be (near, far) with near < far"),
            (self.local_ba_keyframes >= 2, "local_ba_keyframes must be >= 2"),
            (-1.0 < self.min_ncc < 1.0, "min_ncc must be in (-1, 1)"),
            (0.0 <= self.exposure_target_mean <= 255.0, "exposure_target_mean must be in [0, 255]"),
            (1.0 <= self.exposure_max_gain <= 16.0, "exposure_max_gain must be in [1, 16]"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ConfigError(f"SlamConfig: {msg}")
