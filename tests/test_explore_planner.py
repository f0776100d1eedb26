"""The Planner facade: update/decide, the Strategy message, events, errors, a closed loop
with a fake SLAM, and the benchmark function."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from monoexplore.bench.planner import bench_planner, synthetic_room_cloud
from monoexplore.config import from_mapping
from monoexplore.errors import ConfigError, SensorError
from monoexplore.explore import (
    DistanceMethod,
    DronePose,
    ExploreConfig,
    GridGeometry,
    Planner,
    StrategyKind,
)
from monoexplore.explore.config import (
    FreeSpaceMode,
    GridConfig,
    RaycastConfig,
    RayEnds,
    TargetConfig,
)
from monoexplore.geometry.transforms import rpy_to_quat
from monoexplore.messages import (
    Direction,
    DroneState,
    Header,
    PointCloud,
    PoseStamped,
    Rotation,
    Strategy,
)

SMALL = GridConfig(width_cells=120, height_cells=120, origin_xy_m=(-6.0, -6.0))
# the planner's mechanics on a synthetic cloud: rays from the pose to every map point in view,
# with the near field (the settings before issue 11; the seen-point rays are tested apart)
MAP_RAYS = RaycastConfig(rays_to=RayEnds.MAP, near_range_m=1.0, clear_max_height_m=0.7,
                         report_max_height_m=0.7)


# ... and without issue 11's clearances from unknown space (tests/test_explore_safety.py)
LOOSE = TargetConfig(unknown_clearance_m=0.0, path_unknown_clearance_m=0.0)


def _planner(**kw) -> Planner:
    return Planner(ExploreConfig(grid=SMALL, **{"raycast": MAP_RAYS, "targets": LOOSE, **kw}))


def _brute_clearance_m(planner: Planner, x: float, y: float) -> float:
    rows, cols = np.nonzero(planner.occupancy.obstacle)
    r, c = planner.occupancy.geometry.cell_of(x, y)
    return float(np.hypot(rows - r, cols - c).min() * 0.1) if len(rows) else math.inf


def test_update_and_decide_give_a_safe_strategy() -> None:
    planner = _planner()
    pose = DronePose(0.0, 0.0, 1.0, 0.0, stamp_ns=123)
    assert planner.update(synthetic_room_cloud(4.5, 5000), pose)
    msg = planner.decide(pose, altitude_m=0.97)
    assert isinstance(msg, Strategy) and msg.drone_state is DroneState.SENDING_ACTION
    assert msg.header.frame_id == "map" and msg.header.stamp_ns == 123 and msg.header.seq == 1
    assert isinstance(msg.degree, int) and -180 < msg.degree <= 180
    assert msg.yaw == pytest.approx(math.radians(msg.degree)) and msg.altitude == 0.97
    assert msg.direction in Direction and msg.rot in Rotation and msg.z == 1.0
    assert _brute_clearance_m(planner, msg.x, msg.y) >= 1.2
    assert planner.decide(pose).header.seq == 2


def test_pose_stamped_and_point_cloud_messages_are_accepted() -> None:
    planner = _planner()
    cloud = PointCloud(Header(0, 0, "map"), synthetic_room_cloud(4.5, 3000))
    pose = PoseStamped(Header(0, 5, "map"), (0.5, 0.2, 1.0), rpy_to_quat(0.0, 0.0, 0.3))
    dp = DronePose.from_pose_stamped(pose)
    assert (dp.x, dp.y, dp.z, dp.stamp_ns) == (0.5, 0.2, 1.0, 5) and dp.yaw == pytest.approx(0.3)
    planner.update(cloud, pose)
    assert planner.last_decision is None
    planner.decide(pose)
    assert planner.last_decision is not None and planner.last_decision.is_action


def test_distances_are_recomputed_only_when_the_grid_changes() -> None:
    planner = _planner()
    cloud, pose = synthetic_room_cloud(4.5, 3000), DronePose(0.0, 0.0, 1.0, 0.0)
    planner.update(cloud, pose)
    planner.plan(pose)
    n = planner.distances.recomputations
    assert not planner.update(cloud, pose)  # same cloud, same view: nothing new
    planner.plan(pose)
    assert planner.distances.recomputations == n
    planner.update(cloud, DronePose(0.0, 0.0, 1.0, 1.5))  # a new view adds free cells
    planner.plan(pose)
    assert planner.distances.recomputations == n + 1


def test_bad_input_is_rejected_without_touching_the_map() -> None:
    planner = _planner()
    planner.update(synthetic_room_cloud(4.5, 2000), DronePose(0.0, 0.0, 1.0, 0.0))
    before, version = planner.occupancy.data().copy(), planner.occupancy.version
    bad = synthetic_room_cloud(4.5, 2000)
    bad[7, 1] = np.nan
    with pytest.raises(SensorError, match="non-finite"):
        planner.update(bad, DronePose(1.0, 0.0, 1.0, 0.0))
    with pytest.raises(SensorError, match="finite"):
        DronePose(math.nan, 0.0, 1.0, 0.0)
    with pytest.raises(ConfigError, match="factor"):
        planner.rescale((0.0, 0.0, 0.0), -2.0)
    with pytest.raises(ConfigError, match="fixed point"):
        planner.rescale((0.0,), 1.1)
    with pytest.raises(SensorError, match="tracking-loss"):
        planner.tracking_lost(math.inf, 0.0)
    assert planner.occupancy.version == version
    np.testing.assert_array_equal(planner.occupancy.data(), before)


def test_tracking_loss_positions_are_avoided() -> None:
    planner = _planner()
    cloud, pose = synthetic_room_cloud(4.5, 5000), DronePose(0.0, 0.0, 1.0, 0.0)
    planner.update(cloud, pose)
    first = planner.plan(pose)
    planner.tracking_lost(first.x, first.y)
    second = planner.plan(pose)
    assert second.is_action and math.hypot(second.x - first.x, second.y - first.y) > 0.5


def test_rescale_under_the_planner_moves_everything() -> None:
    planner = _planner()
    cloud, pose = synthetic_room_cloud(2.5, 4000), DronePose(0.0, 0.0, 1.0, 0.0)
    planner.update(cloud, pose)
    free_before, pts_before = planner.occupancy.free.sum(), planner.occupancy.points.copy()
    planner.rescale((0.5, 0.0, 1.0), 1.5)
    expected = np.array([0.5, 0.0, 1.0]) + 1.5 * (pts_before - [0.5, 0.0, 1.0])
    np.testing.assert_allclose(planner.occupancy.points, expected)
    assert planner.occupancy.free.sum() > 1.8 * free_before  # area grows by 1.5^2 = 2.25
    assert planner.visited.visited.sum() > 49


def test_dra_method_and_yaml_style_config() -> None:
    cfg = from_mapping(ExploreConfig, {
        "strategy": "nearest_frontier", "distance_method": "dra",
        "grid": {"width_cells": 60, "height_cells": 60, "origin_xy_m": [-3.0, -3.0]},
        "frontier": {"clearance_m": 0.5}, "raycast": {"rays_to": "map", "near_range_m": 1.0},
    })
    assert cfg.strategy is StrategyKind.NEAREST_FRONTIER
    assert cfg.distance_method is DistanceMethod.DRA
    planner = Planner(cfg)
    planner.update(synthetic_room_cloud(2.0, 2000), DronePose(0.0, 0.0, 1.0, 0.0))
    d = planner.plan(DronePose(0.0, 0.0, 1.0, 0.0))
    assert d.is_action and len(d.path_xy) >= 1
    with pytest.raises(ConfigError, match="strategy"):
        from_mapping(ExploreConfig, {"strategy": "spiral"})
    with pytest.raises(ConfigError, match="path_clearance_m"):
        from_mapping(ExploreConfig, {"targets": {"path_clearance_m": 2.0}})
    thesis = from_mapping(ExploreConfig, {"raycast": {"mode": "fov_rays"}})
    assert thesis.raycast.mode is FreeSpaceMode.FOV_RAYS
    assert ExploreConfig().raycast.mode is FreeSpaceMode.POINT_RAYS
    for bad in ({"mode": "voxels"}, {"near_range_m": -1.0}, {"end_margin_cells": 1.5},
                {"floor_min_m": 2.0}, {"clear_max_height_m": 0.0},
                {"report_max_height_m": 1.5}):
        with pytest.raises(ConfigError, match="raycast"):
            from_mapping(ExploreConfig, {"raycast": bad})


def _fake_slam_view(world: np.ndarray, pose: DronePose, fov_deg: float = 80.0,
                    range_m: float = 5.0) -> np.ndarray:
    """Points of the true map inside the camera's horizontal field of view and range."""
    d = world[:, :2] - [pose.x, pose.y]
    bearing = np.degrees(np.arctan2(d[:, 1], d[:, 0]) - pose.yaw)
    rel = (bearing + 180.0) % 360.0 - 180.0
    return world[(np.abs(rel) <= fov_deg / 2) & (np.hypot(d[:, 0], d[:, 1]) <= range_m)]


def test_closed_loop_exploration_grows_knowledge_and_stays_safe() -> None:
    world = synthetic_room_cloud(4.5, 8000, seed=2)
    planner = _planner()
    pose, seen = DronePose(0.0, 0.0, 1.0, 0.0), np.zeros(len(world), dtype=bool)
    known = []
    for _ in range(40):
        view = _fake_slam_view(world, pose)
        seen |= np.isin(world[:, 0], view[:, 0])
        planner.update(world[seen], pose)
        known.append(int((planner.occupancy.data() >= 0).sum()))
        d = planner.plan(pose)
        if not d.is_action:
            break
        assert _brute_clearance_m(planner, d.x, d.y) >= 1.2
        # inside the true room (walls at x in [-3.15, 5.85], y in [-3.15, 4.05])
        assert -3.15 + 1.0 < d.x < 5.85 - 1.0 and -3.15 + 1.0 < d.y < 4.05 - 1.0
        pose = DronePose(d.x, d.y, pose.z, math.radians(d.yaw_deg))
    assert len(known) >= 10 and known[-1] > 2 * known[0]


def _desk_room(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A 6 m room (walls at +-3 m, textured 0.2-2.5 m), a textured floor, and a 0.75 m desk at
    x 1-2, y -0.5-0.5 whose faces show only a few features. Returns (cloud, desk mask)."""
    n = 1500
    side = rng.integers(0, 4, n)
    u = rng.uniform(-3, 3, n)
    wx = np.where(side == 0, 3.0, np.where(side == 1, -3.0, u))
    wy = np.where(side == 2, 3.0, np.where(side == 3, -3.0, u))
    walls = np.column_stack([wx, wy, rng.uniform(0.2, 2.5, n)])
    floor = np.column_stack([rng.uniform(-2.9, 2.9, (3000, 2)), rng.normal(0.0, 0.02, 3000)])
    floor = floor[~((np.abs(floor[:, 0] - 1.5) < 0.55) & (np.abs(floor[:, 1]) < 0.55))]
    front = np.column_stack([np.full(12, 1.0), rng.uniform(-0.5, 0.5, 12),
                             rng.uniform(0.2, 0.75, 12)])
    top = np.column_stack([rng.uniform(1.0, 2.0, 12), rng.uniform(-0.5, 0.5, 12),
                           np.full(12, 0.75)])
    xs, ys = GridGeometry.from_config(SMALL).centres()
    desk = (np.abs(xs - 1.5) < 0.5) & (np.abs(ys) < 0.5)
    return np.concatenate([walls, floor, front, top]), desk


@pytest.mark.parametrize("mode", list(FreeSpaceMode))
def test_a_low_desk_with_few_features_is_not_marked_free(mode: FreeSpaceMode) -> None:
    cloud, desk = _desk_room(np.random.default_rng(5))
    planner = _planner(raycast=dataclasses.replace(MAP_RAYS, mode=mode))
    for x, yaw in ((-2.0, 0.0), (-1.5, 0.3), (-1.5, -0.3), (-0.5, 0.0)):
        planner.update(cloud, DronePose(x, 0.0, 1.0, yaw))
    free = planner.occupancy.known_free
    xs, ys = planner.occupancy.geometry.centres()
    ahead = (xs > -1.0) & (xs < 0.8) & (np.abs(ys) < 0.5)  # the floor before the desk
    if mode is FreeSpaceMode.FOV_RAYS:  # the thesis: rays to the far wall cross the desk top
        assert free[desk].mean() > 0.5
    else:  # our point rays: nothing low enough crosses the desk (a dilated edge at most)
        assert free[desk].mean() < 0.1
    assert free[ahead].mean() > 0.9


def test_bench_planner_writes_json(tmp_path) -> None:
    out = tmp_path / "bench.json"
    res = bench_planner(str(out), sizes=(60, 100), points=2000, repeats=3, dra_sizes=(40,))
    data = json.loads(out.read_text())
    assert set(data["planner_ms_p50"]) == {"60", "100"} and data == res
    assert set(data["decision_ms_p50"]) == {"60", "100"}
    for r in data["sizes"]:  # a decision is the update and the plan; planner_ms_p50 the plan
        assert 0 < r["planner_ms_p50"] < r["decision_ms_p50"]
        assert r["update_ms_p50"] < r["decision_ms_p50"]
    dt = data["distance_transforms"][0]
    assert dt["size"] == 40 and dt["obstacle_cells"] > 0
    assert 0 <= dt["dra_max_relative_error"] <= dt["dra_relative_error_bound"]
    with pytest.raises(ConfigError):
        bench_planner(None, sizes=(), points=10)
