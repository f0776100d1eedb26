"""Point-cloud filtering before the occupancy grid (thesis §5.2.2, Algorithm 1).

Two steps, in the thesis's order: radius outlier removal (isolated features are not obstacles)
then a pass-through on z (features on the floor or above the fly zone are not obstacles).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from monoexplore.errors import SensorError
from monoexplore.explore.config import CloudFilterConfig


def as_points(points: np.ndarray) -> np.ndarray:
    """Validate an (N, 3) cloud; NaN/inf rows are an error, not silently used."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise SensorError(f"point cloud must have shape (N, 3), got {pts.shape}")
    if not np.isfinite(pts).all():
        bad = int((~np.isfinite(pts)).any(axis=1).sum())
        raise SensorError(f"point cloud has {bad} non-finite point(s)")
    return pts


def neighbour_counts(points: np.ndarray, radius_m: float) -> np.ndarray:
    """Number of *other* points within ``radius_m`` of each point (KD-tree pair search)."""
    n = len(points)
    if n < 2:
        return np.zeros(n, dtype=np.int64)
    tree = cKDTree(points, leafsize=32, balanced_tree=False, compact_nodes=False)
    pairs = tree.query_pairs(radius_m, output_type="ndarray")
    return np.bincount(pairs.ravel(), minlength=n)


def radius_outlier_removal(points: np.ndarray, radius_m: float, min_neighbours: int) -> np.ndarray:
    """Algorithm 1 (intent): keep points with at least ``min_neighbours`` others within radius.

    The thesis's pseudo-code appends P_i when ``|B| < min_neighbour + 1`` (B includes P_i),
    i.e. it keeps the isolated points; its text and PCL's filter keep the supported ones.
    """
    if min_neighbours == 0:
        return points
    return points[neighbour_counts(points, radius_m) >= min_neighbours]


def pass_through_z(points: np.ndarray, z_min_m: float, z_max_m: float) -> np.ndarray:
    """PCL PassThrough on z: keep ``z_min_m <= z <= z_max_m`` (thesis: 0.2 m to 3 m)."""
    z = points[:, 2]
    return points[(z >= z_min_m) & (z <= z_max_m)]


def filter_cloud_layers(
    points: np.ndarray, cfg: CloudFilterConfig, floor_min_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """The §5.2.2 filter for two uses: (obstacle points, ray points).

    One radius outlier removal over ``floor_min_m .. z_max_m`` (plus the radius), then two
    pass-throughs: the thesis's ``z_min_m .. z_max_m`` for obstacles, and ``floor_min_m ..
    z_max_m`` for the ends of free-space rays, which need the floor points the thesis drops.
    The obstacle points are exactly :func:`filter_cloud`'s when ``floor_min_m >= z_min_m``.
    """
    pts = as_points(points)
    lo = min(floor_min_m, cfg.z_min_m)
    pts = pass_through_z(pts, lo - cfg.radius_m, cfg.z_max_m + cfg.radius_m)
    pts = radius_outlier_removal(pts, cfg.radius_m, cfg.min_neighbours)
    return pass_through_z(pts, cfg.z_min_m, cfg.z_max_m), pass_through_z(pts, lo, cfg.z_max_m)


def filter_cloud(points: np.ndarray, cfg: CloudFilterConfig) -> np.ndarray:
    """§5.2.2: radius outlier removal, then the pass-through; returns the reliable points.

    Points farther than ``radius_m`` outside the z band can neither survive the pass-through
    nor be a neighbour of a point that does, so they are dropped first: same result, less work.
    """
    pts = as_points(points)
    pts = pass_through_z(pts, cfg.z_min_m - cfg.radius_m, cfg.z_max_m + cfg.radius_m)
    pts = radius_outlier_removal(pts, cfg.radius_m, cfg.min_neighbours)
    return pass_through_z(pts, cfg.z_min_m, cfg.z_max_m)
