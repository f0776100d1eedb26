"""Point-cloud filtering (thesis §5.2.2, Algorithm 1 intent + pass-through)."""

from __future__ import annotations

import numpy as np
import pytest

from monoexplore.config import from_mapping
from monoexplore.errors import ConfigError, SensorError
from monoexplore.explore.cloud_filter import (
    filter_cloud,
    filter_cloud_layers,
    neighbour_counts,
    pass_through_z,
    radius_outlier_removal,
)
from monoexplore.explore.config import CloudFilterConfig, ExploreConfig


def _cluster() -> np.ndarray:
    return np.array(
        [
            [0.0, 0.0, 1.0],  # triple: each has 2 neighbours within 0.2 m
            [0.1, 0.0, 1.0],
            [0.0, 0.1, 1.0],
            [2.0, 0.0, 1.0],  # pair: each has 1 neighbour
            [2.1, 0.0, 1.0],
            [5.0, 5.0, 1.0],  # isolated
        ]
    )


def test_neighbour_counts_exclude_the_point_itself() -> None:
    assert neighbour_counts(_cluster(), 0.2).tolist() == [2, 2, 2, 1, 1, 0]


def test_radius_outlier_removal_keeps_supported_points_not_isolated_ones() -> None:
    kept = radius_outlier_removal(_cluster(), 0.2, 2)
    np.testing.assert_array_equal(kept, _cluster()[:3])
    # min_neighbours = 1 keeps the pair too; the printed (inverted) test would keep [5, 5].
    kept1 = radius_outlier_removal(_cluster(), 0.2, 1)
    np.testing.assert_array_equal(kept1, _cluster()[:5])
    assert not any((kept1 == [5.0, 5.0, 1.0]).all(axis=1))


def test_radius_is_a_distance_not_a_count() -> None:
    pts = np.array([[0.0, 0.0, 1.0], [0.19, 0.0, 1.0], [0.0, 0.21, 1.0]])
    assert neighbour_counts(pts, 0.2).tolist() == [1, 1, 0]


def test_pass_through_keeps_the_closed_interval() -> None:
    z = np.array([0.19, 0.2, 1.0, 3.0, 3.01])
    pts = np.column_stack([np.arange(5.0), np.zeros(5), z])
    np.testing.assert_array_equal(pass_through_z(pts, 0.2, 3.0)[:, 2], [0.2, 1.0, 3.0])


def test_filter_order_is_outliers_first_then_pass_through() -> None:
    # A point at 2 m supported only by floor points survives: neighbours are counted first.
    pts = np.array([[0.0, 0.0, 0.3], [0.0, 0.1, 0.1], [0.1, 0.0, 0.1], [3.0, 3.0, 1.0]])
    out = filter_cloud(pts, CloudFilterConfig(radius_m=0.25, min_neighbours=2))
    np.testing.assert_array_equal(out, pts[:1])


def test_empty_and_single_point_clouds() -> None:
    assert filter_cloud(np.zeros((0, 3)), CloudFilterConfig()).shape == (0, 3)
    assert filter_cloud(np.array([[0.0, 0.0, 1.0]]), CloudFilterConfig()).shape == (0, 3)


@pytest.mark.parametrize(
    "bad",
    [np.zeros((4, 2)), np.zeros(3), np.array([[0.0, np.nan, 1.0]]), np.array([[np.inf, 0, 1]])],
)
def test_bad_clouds_raise_a_sensor_error(bad: np.ndarray) -> None:
    with pytest.raises(SensorError, match="point cloud"):
        filter_cloud(bad, CloudFilterConfig())


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="z_min_m"):
        CloudFilterConfig(z_min_m=2.0, z_max_m=1.0)
    with pytest.raises(ConfigError, match="radius_m"):
        CloudFilterConfig(radius_m=0.0)
    with pytest.raises(ConfigError, match=r"cloud_filter\.radious_m"):
        from_mapping(ExploreConfig, {"cloud_filter": {"radious_m": 0.3}})
    cfg = from_mapping(ExploreConfig, {"cloud_filter": {"min_neighbours": 3}})
    assert cfg.cloud_filter.min_neighbours == 3 and cfg.cloud_filter.z_max_m == 3.0


def test_early_z_cut_gives_the_thesis_order_result() -> None:
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(0, 2, (3000, 2)), rng.uniform(-0.5, 3.5, 3000)])
    cfg = CloudFilterConfig()
    reference = pass_through_z(radius_outlier_removal(pts, cfg.radius_m, cfg.min_neighbours),
                               cfg.z_min_m, cfg.z_max_m)
    np.testing.assert_array_equal(filter_cloud(pts, cfg), reference)


def test_filter_layers_keep_floor_points_for_rays_only() -> None:
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0, 1, (1500, 2)), rng.uniform(-0.4, 3.4, 1500)])
    cfg = CloudFilterConfig()
    obstacles, rays = filter_cloud_layers(pts, cfg, floor_min_m=0.2)
    np.testing.assert_array_equal(obstacles, filter_cloud(pts, cfg))  # the thesis's filter
    np.testing.assert_array_equal(rays, obstacles)
    obstacles, rays = filter_cloud_layers(pts, cfg, floor_min_m=-0.3)
    assert obstacles[:, 2].min() >= 0.2 and rays[:, 2].min() >= -0.3
    low = int((rays[:, 2] < 0.2).sum())
    assert low > 100 and len(rays) == len(obstacles) + low
    far = np.array([[9.0, 9.0, 0.0]])  # an isolated floor point is an outlier for rays too
    assert len(filter_cloud_layers(np.concatenate([pts, far]), cfg, -0.3)[1]) == len(rays)
    with pytest.raises(SensorError):
        filter_cloud_layers(np.zeros((3, 2)), cfg, -0.3)
