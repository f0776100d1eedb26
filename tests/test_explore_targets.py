"""Next target (thesis §5.3.1): utilities, FFC, sectors, fallback, and safety properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.explore.config import ExploreConfig, TargetConfig
from monoexplore.explore.decision import DecisionKind, decide_dynamic
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.raycast import ray_directions
from monoexplore.explore.targets import (
    TargetKind,
    backward_utility,
    cell_masks,
    choose_target,
    first_fitting_cells,
    forward_utility,
    planning_maps,
    sector_offsets_deg,
)
from monoexplore.explore.visited import disc_mask

CFG = TargetConfig()


def brute_distance_m(geo: GridGeometry, obstacle: np.ndarray, row: int, col: int) -> float:
    r, c = np.nonzero(obstacle)
    if len(r) == 0:
        return np.inf
    return float(np.sqrt((r - row) ** 2 + (c - col) ** 2).min() * geo.resolution_m)


def test_forward_utility_eq_5_6() -> None:
    u = forward_utility(np.array([2.2, 1.7, 3.2]), np.array([1.5, 0.5, 0.0]), CFG)
    # Delta = (1, 1) -> 1; Delta_unk = 0 -> floored at epsilon; (2, 0.5) -> 1 / (2 * 0.25)
    np.testing.assert_allclose(u, [1.0, 1.0 / 1.25e-4, 2.0])


def test_backward_utility_eq_5_8() -> None:
    np.testing.assert_allclose(backward_utility(np.array([0.0, 2.5, 1.2])), [1.0, 2.5, 1.2])


def test_sectors_partition_the_circle_nearest_heading_first() -> None:
    fov, fwd, back = (sector_offsets_deg(-1, 40), sector_offsets_deg(40, 90),
                      sector_offsets_deg(90, 180))
    assert fov[:3].tolist() == [0, 1, -1] and len(fov) == 81
    assert len(fwd) == 100 and len(back) == 179
    allv = np.mod(np.concatenate([fov, fwd, back]), 360)
    assert sorted(allv.tolist()) == list(range(360))


def _room(w: int = 60, h: int = 60) -> tuple[GridGeometry, np.ndarray]:
    geo = GridGeometry(w, h, 0.1, (0.0, 0.0))
    obstacle = np.zeros((h, w), dtype=bool)
    obstacle[0, :] = obstacle[-1, :] = obstacle[:, 0] = obstacle[:, -1] = True
    return geo, obstacle


def test_ffc_returns_the_first_fitting_cell_along_each_ray() -> None:
    geo, obstacle = _room()
    visited = np.zeros(geo.shape, dtype=bool)
    visited[25:36, 25:36] = True  # around the drone at (30, 30)
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool), visited)
    found, rows, cols = first_fitting_cells(maps, cell_masks(maps, CFG), (30, 30),
                                            np.array([0, 90, 180]), 0.6)
    assert found.all()
    assert (rows.tolist(), cols.tolist()) == ([30, 36, 30], [36, 30, 24])


def test_ffc_stops_at_obstacles_and_unknown_space() -> None:
    geo, obstacle = _room()
    obstacle[20:40, 33] = True  # a wall 0.3 m ahead: the ray cannot pass it
    unknown = np.zeros(geo.shape, dtype=bool)
    unknown[36:, :] = True  # everything 0.6 m north of the drone and beyond is unknown
    maps = planning_maps(geo, obstacle, unknown)
    masks = cell_masks(maps, CFG)
    found, _, _ = first_fitting_cells(maps, masks, (30, 30), np.array([0, 90]), 0.6)
    assert found.tolist() == [False, False]
    # the drone sits 0.3 m from the wall: it may back away along cells no closer than that
    found, r, c = first_fitting_cells(maps, masks, (30, 30), np.array([180]), 0.6)
    assert found[0] and (int(r[0]), int(c[0])) == (30, 21)  # first cell 1.2 m from the wall


def test_targets_and_paths_keep_clear_of_unknown_space() -> None:
    """Issue 11: unknown space may hide a featureless wall. A target is at least
    ``unknown_clearance_m`` from it, a path ``path_unknown_clearance_m``."""
    geo, obstacle = _room()
    unknown = np.zeros(geo.shape, dtype=bool)
    unknown[:, 45:] = True  # a plain wall somewhere past x = 4.5 m: never seen
    maps = planning_maps(geo, obstacle, unknown)
    found, r, c = first_fitting_cells(maps, cell_masks(maps, CFG), (30, 30), np.array([0]), 0.6,
                                      CFG.path_unknown_clearance_m)
    assert found[0] and int(r[0]) == 30
    assert maps.dist_unk_m[r[0], c[0]] >= CFG.unknown_clearance_m
    assert geo.centre_of(int(r[0]), int(c[0]))[0] <= 4.5 - CFG.unknown_clearance_m + 1e-9
    # a cell that fits but lies behind a narrow gap closer than the path clearance: not reached
    unknown[:29, 33:36] = unknown[32:, 33:36] = True  # a 0.3 m slot between unknown blocks
    maps = planning_maps(geo, obstacle, unknown)
    found, _, _ = first_fitting_cells(maps, cell_masks(maps, CFG), (30, 30), np.array([0]), 0.6,
                                      CFG.path_unknown_clearance_m)
    assert not found[0]
    loose = TargetConfig(unknown_clearance_m=0.0, path_unknown_clearance_m=0.0)
    found, _, _ = first_fitting_cells(maps, cell_masks(maps, loose), (30, 30), np.array([0]),
                                      0.6, 0.0)
    assert found[0]  # the same slot is flown through when unknown space is trusted


@given(st.integers(0, 2**32 - 1))
def test_ffc_never_returns_an_unsafe_or_visited_cell(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geo, obstacle = _room(50, 50)
    obstacle |= rng.random(geo.shape) < 0.01
    visited = rng.random(geo.shape) < 0.3
    unknown = rng.random(geo.shape) < 0.1
    maps = planning_maps(geo, obstacle, unknown, visited)
    start = (int(rng.integers(1, 49)), int(rng.integers(1, 49)))
    found, rows, cols = first_fitting_cells(maps, cell_masks(maps, CFG), start, np.arange(360),
                                            0.6)
    for r, c in zip(rows[found], cols[found], strict=True):
        assert brute_distance_m(geo, obstacle, r, c) >= CFG.safety_distance_m - 1e-9
        assert not visited[r, c] and not unknown[r, c]


def test_fov_sector_comes_first_then_forward_then_behind() -> None:
    geo, obstacle = _room()
    pose = DronePose(3.05, 3.05, 1.0, 0.0)
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool))
    assert choose_target(maps, pose, CFG).kind is TargetKind.FOV
    visited = np.zeros(geo.shape, dtype=bool)
    visited[:, 30:] = True  # everything ahead (x >= 3.0 m) visited, sides too
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool), visited)
    t = choose_target(maps, pose, CFG)
    assert t.kind is TargetKind.BACKWARD and t.col < 30


def test_forward_sector_used_when_the_fov_has_nothing() -> None:
    geo, obstacle = _room()
    rr, cc = np.indices(geo.shape)
    bearing = np.degrees(np.arctan2(rr - 30, cc - 30))
    visited = (np.abs(bearing) <= 45) | ((rr - 30) ** 2 + (cc - 30) ** 2 <= 16)  # cone ahead
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool), visited)
    t = choose_target(maps, DronePose(3.05, 3.05, 1.0, 0.0), CFG)
    assert t.kind is TargetKind.FORWARD


def _dead_end() -> tuple[GridGeometry, np.ndarray, np.ndarray, DronePose]:
    """Fig. 5.11: a 2.9 m wide corridor closed at x = 5 m, visited up to the drone, which sits
    1.25 m from the end wall looking at it."""
    geo = GridGeometry(60, 40, 0.1, (0.0, 0.0))
    obstacle = np.zeros(geo.shape, dtype=bool)
    obstacle[5, :51] = obstacle[34, :51] = True
    obstacle[5:35, 50] = True
    visited = np.zeros(geo.shape, dtype=bool)
    visited[6:34, :39] = True  # col 39 (x = 3.95 m) is 1.1 m from the end wall
    return geo, obstacle, visited, DronePose(3.75, 1.95, 1.0, 0.0)


def test_fallback_fires_in_the_dead_end_corridor() -> None:
    geo, obstacle, visited, pose = _dead_end()
    unknown = np.ones(geo.shape, dtype=bool)
    unknown[6:34, :50] = False  # the corridor is known free, outside it nothing is known
    maps = planning_maps(geo, obstacle, unknown, visited)
    t = choose_target(maps, pose, CFG)
    assert t.kind is TargetKind.FALLBACK
    x, y = geo.centre_of(t.row, t.col)
    assert abs(np.hypot(x - pose.x, y - pose.y) - CFG.fallback_radius_m) < 0.1
    assert x < pose.x  # back, away from the end wall
    assert brute_distance_m(geo, obstacle, t.row, t.col) >= 1.2
    d = decide_dynamic(maps, pose, ExploreConfig())
    assert d.kind is DecisionKind.FALLBACK and d.yaw_deg in (45, -45)


def test_no_target_at_all_means_hover() -> None:
    geo = GridGeometry(20, 20, 0.1, (0.0, 0.0))  # 2 m x 2 m box: nowhere is 1.2 m from a wall
    obstacle = np.zeros(geo.shape, dtype=bool)
    obstacle[0, :] = obstacle[-1, :] = obstacle[:, 0] = obstacle[:, -1] = True
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool))
    pose = DronePose(1.05, 1.05, 1.0, 0.0)
    assert choose_target(maps, pose, CFG).kind is TargetKind.NONE
    assert decide_dynamic(maps, pose, ExploreConfig()).kind is DecisionKind.NONE
    outside = DronePose(-5.0, 1.0, 1.0, 0.0)
    assert choose_target(maps, outside, CFG).kind is TargetKind.NONE
    tiny = GridGeometry(3, 3, 0.1, (0.0, 0.0))  # smaller than the fallback circle
    tiny_maps = planning_maps(tiny, np.zeros(tiny.shape, bool), np.zeros(tiny.shape, bool))
    assert choose_target(tiny_maps, DronePose(0.15, 0.15, 1.0, 0.0), CFG).kind is TargetKind.NONE


def test_no_explore_positions_are_never_chosen() -> None:
    geo, obstacle = _room()
    pose = DronePose(3.05, 3.05, 1.0, 0.0)
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool))
    first = choose_target(maps, pose, CFG)
    x, y = geo.centre_of(first.row, first.col)
    banned = disc_mask(geo, np.array([[x, y]]), CFG.no_explore_radius_m)
    maps = planning_maps(geo, obstacle, np.zeros(geo.shape, bool), no_explore=banned)
    second = choose_target(maps, pose, CFG)
    assert second.kind is not TargetKind.NONE and not banned[second.row, second.col]


@st.composite
def random_scene(draw):
    w, h = draw(st.integers(20, 70)), draw(st.integers(20, 70))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    obstacle = np.zeros((h, w), dtype=bool)
    for _ in range(draw(st.integers(0, 6))):  # rectangles of features
        r, c = rng.integers(0, h), rng.integers(0, w)
        obstacle[r : r + rng.integers(1, 15), c : c + rng.integers(1, 4)] = True
    obstacle |= rng.random((h, w)) < draw(st.sampled_from([0.0, 0.002, 0.02]))
    unknown = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.2, 0.6]))
    visited = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.3, 0.9]))
    pose = DronePose(draw(st.floats(0.0, w * 0.1 - 1e-6)), draw(st.floats(0.0, h * 0.1 - 1e-6)),
                     1.0, draw(st.floats(-np.pi, np.pi)))
    return GridGeometry(w, h, 0.1, (0.0, 0.0)), obstacle, unknown, visited, pose


@given(random_scene(), st.booleans())
def test_property_no_target_inside_or_near_an_obstacle_or_off_the_grid(scene, known) -> None:
    geo, obstacle, unknown, visited, pose = scene
    cfg = ExploreConfig(targets=TargetConfig(require_known_free=known))
    maps = planning_maps(geo, obstacle, unknown, visited)
    d = decide_dynamic(maps, pose, cfg)
    if d.kind is DecisionKind.NONE:
        assert (d.x, d.y) == (pose.x, pose.y)
        return
    row, col = geo.cell_of(d.x, d.y)
    assert geo.inside(row, col)
    assert not obstacle[row, col]
    assert brute_distance_m(geo, obstacle, row, col) >= cfg.targets.safety_distance_m - 1e-9
    assert -180 < d.yaw_deg <= 180


@pytest.mark.parametrize("yaw_deg", [0.0, 37.4, -90.0, 179.6])
def test_ray_directions_round_to_table_degrees(yaw_deg: float) -> None:
    dirs = ray_directions(yaw_deg, np.array([-40, 0, 40]))
    assert ((dirs >= 0) & (dirs < 360)).all()
    assert dirs[1] == round(yaw_deg) % 360
