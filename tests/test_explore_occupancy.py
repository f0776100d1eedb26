"""Occupancy grid (thesis §5.2.2-5.2.4): density heuristic, ray-cast free space (the thesis's
2-D field-of-view rays and our 3-D point rays), visited square, consistency under point moves,
and rescaling."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.explore.config import FreeSpaceMode, GridConfig, RaycastConfig
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.occupancy import OccupancyMap, density_probability
from monoexplore.explore.raycast import ray_cells, table_for
from monoexplore.explore.visited import VisitedMap, square_slices, visited_square
from monoexplore.messages import Header

GRID = GridConfig(resolution_m=0.1, width_cells=50, height_cells=50, origin_xy_m=(0.0, 0.0))
FOV = RaycastConfig(mode=FreeSpaceMode.FOV_RAYS)  # the thesis's 2-D rays


def _points_in_cell(row: int, col: int, n: int, z: float = 1.0) -> np.ndarray:
    x, y = (col + 0.5) * 0.1, (row + 0.5) * 0.1
    return np.column_stack([np.full(n, x), np.full(n, y), np.full(n, z)])


def _wall(col: int, rows: range, n: int = 4) -> np.ndarray:
    return np.concatenate([_points_in_cell(r, col, n) for r in rows])


def test_density_heuristic_eq_5_3() -> None:
    probs = density_probability(np.arange(7), (0.1, 0.4, 0.7, 1.0))
    np.testing.assert_allclose(probs, [0.0, 0.1, 0.4, 0.7, 1.0, 1.0, 1.0])


def test_grid_values_and_obstacle_threshold() -> None:
    occ = OccupancyMap(GRID, RaycastConfig())
    pts = np.concatenate([_points_in_cell(1, 1, 1), _points_in_cell(1, 2, 2),
                          _points_in_cell(1, 3, 3), _points_in_cell(1, 4, 9)])
    occ.set_points(pts)
    data = occ.data()
    assert data.dtype == np.int8
    assert data[1, 2:5].tolist() == [40, 70, 100]
    assert occ.obstacle[1, 1:5].tolist() == [False, True, True, True]  # > 1/3
    assert data[1, 1] == -1  # one point and never seen free: no evidence either way
    assert (data[0] == -1).all() and (data == -1).sum() == 50 * 50 - 3
    occ.free[1, 1] = occ.floor_proven[1, 1] = True  # seen free: one point reads as 0.1
    assert occ.data()[1, 1] == 10 and occ.known_free[1, 1] and not occ.unknown[1, 1]


def test_free_space_stops_at_the_first_obstacle() -> None:
    occ = OccupancyMap(GRID, FOV)
    occ.set_points(_wall(30, range(20, 31)))
    assert occ.integrate_view(DronePose(1.05, 2.55, 1.0, 0.0))  # cell (25, 10), looking +x
    assert occ.free[25, 10:30].all()
    assert not occ.free[25, 30] and occ.obstacle[25, 30]
    assert not occ.free[25, 31:].any()
    assert occ.data()[25, 10] == 0 and occ.data()[25, 31] == -1


def test_a_ray_that_hits_nothing_gives_no_information() -> None:
    occ = OccupancyMap(GRID, FOV)
    occ.set_points(_wall(30, range(20, 31)))
    occ.integrate_view(DronePose(1.05, 2.55, 1.0, 0.0))
    geo = occ.geometry
    rows, cols, inside = ray_cells(table_for(geo), geo, (25, 10), np.array([40]))
    ray = list(zip(rows[inside].tolist(), cols[inside].tolist(), strict=True))
    assert not any(occ.obstacle[r, c] for r, c in ray)  # the 40 deg ray misses the wall
    assert not any(occ.free[r, c] for r, c in ray[1:])
    empty = OccupancyMap(GRID, FOV)  # a clean room: nothing to see
    assert not empty.integrate_view(DronePose(2.5, 2.5, 1.0, 1.0))
    assert not empty.free.any()


def test_max_range_limits_free_space() -> None:
    occ = OccupancyMap(GRID, RaycastConfig(mode=FreeSpaceMode.FOV_RAYS, max_range_m=1.0))
    occ.set_points(_wall(30, range(20, 31)))
    occ.integrate_view(DronePose(1.05, 2.55, 1.0, 0.0))
    assert not occ.free.any()  # the wall is 2 m away: out of range


def test_obstacles_follow_moved_points_and_win_over_free() -> None:
    occ = OccupancyMap(GRID, FOV)
    occ.set_points(_wall(30, range(20, 31)))
    occ.integrate_view(DronePose(1.05, 2.55, 1.0, 0.0))
    v = occ.version
    occ.set_points(_wall(20, range(20, 31)))  # bundle adjustment moved the wall 1 m closer
    assert occ.version > v
    assert not occ.obstacle[:, 30].any() and occ.obstacle[25, 20]
    assert occ.data()[25, 20] == 100 and not occ.known_free[25, 20]
    assert occ.data()[25, 25] == 0  # seen free before, still free
    assert occ.data()[25, 30] == -1  # the old wall cell: no point there any more, never seen
    same = occ.version
    assert not occ.set_points(_wall(20, range(20, 31)))
    assert occ.version == same


# --- 3-D point rays (the default) ------------------------------------------------------------
POSE = DronePose(1.05, 2.55, 1.0, 0.0)  # cell (25, 10), camera 1 m up, looking +x


def _point_map(points: np.ndarray, **kw) -> OccupancyMap:
    base = {"near_range_m": 0.0, "clear_max_height_m": 0.7, "report_max_height_m": 0.7}
    occ = OccupancyMap(GRID, RaycastConfig(**{**base, **kw}))
    occ.set_points(points[points[:, 2] >= 0.2], points)  # obstacles: the thesis's z >= 0.2 m
    return occ


def _floor_point(col: int, row: int = 25) -> np.ndarray:
    return _points_in_cell(row, col, 1, z=0.0)


def test_point_ray_clears_only_its_low_part() -> None:
    # ray (25, 10) -> (25, 40): z_i = 1 - i/30 <= 0.7 from i = 9; end margin 2: i <= 28
    occ = _point_map(_floor_point(40))
    assert occ.integrate_view(POSE)
    rows, cols = np.nonzero(occ.free)
    assert set(rows.tolist()) == {25} and cols.tolist() == list(range(19, 39))
    assert occ.data()[25, 19] == 0 and occ.data()[25, 18] == -1 and occ.data()[25, 39] == -1


def test_point_ray_stops_below_what_stands_in_a_cell() -> None:
    desk_front = _wall(30, range(20, 31), n=2)
    desk_front[:, 2] = 0.8  # above the free-marking ceiling: no ray ends there
    occ = _point_map(np.concatenate([_floor_point(40), desk_front]))
    occ.integrate_view(POSE)
    # the dilated point heights start at col 29, where the ray is at 0.37 m < 0.8 + 0.1 m
    assert np.nonzero(occ.free[25])[0].tolist() == list(range(19, 29))
    assert not occ.free[:, 29:].any() and occ.obstacle[25, 30]


def test_point_ray_runs_over_what_stands_lower_than_it() -> None:
    low = _points_in_cell(25, 14, 2, z=0.3)  # height 0.7 (dilated: cols 13-15); ray >= 0.83
    occ = _point_map(np.concatenate([_floor_point(40), low]), end_margin_cells=0)
    occ.integrate_view(POSE)
    assert np.nonzero(occ.free[25])[0].tolist() == list(range(19, 41))
    assert not occ.free[25, 14]  # the low thing itself is an obstacle, never seen free


def test_points_out_of_view_give_nothing() -> None:
    behind, high = _floor_point(2), _points_in_cell(25, 40, 1, z=0.69)
    occ = _point_map(np.concatenate([behind, high]), vertical_half_fov_deg=0.5)
    assert not occ.integrate_view(POSE) and not occ.free.any()  # behind / too steep
    near = _point_map(_points_in_cell(25, 14, 1, z=0.0))  # 68 deg below the horizon
    assert not near.integrate_view(POSE)
    wall = _point_map(_wall(40, range(20, 31)))  # all above 0.7 m: nothing low to see
    assert not wall.integrate_view(POSE) and not wall.free.any()
    assert not _point_map(_floor_point(40), max_range_m=2.0).integrate_view(POSE)


def test_near_field_is_the_thesis_rays_cut_short() -> None:
    occ = _point_map(_wall(40, range(0, 50)), near_range_m=1.5)  # 3 m ahead, all above 0.7 m
    assert occ.integrate_view(POSE)
    assert occ.free[25, 11:26].all() and not occ.free[25, 26:].any()  # 15 cells = 1.5 m
    assert not occ.free[:, :10].any()  # only the camera's wedge
    lone = _point_map(np.concatenate([_wall(40, range(0, 50)), _points_in_cell(25, 20, 1, 0.3)]),
                      near_range_m=1.5)
    lone.integrate_view(POSE)  # one point (no obstacle) still stops it, at its dilated cell
    assert lone.free[25, 11:19].all() and not lone.free[25, 19:].any()
    clean = _point_map(_floor_point(2), near_range_m=1.5)  # nothing ahead: a ray meets nothing
    assert not clean.integrate_view(POSE)


def test_point_rays_follow_a_rescale() -> None:
    occ = _point_map(_floor_point(40))
    occ.rescale((1.05, 2.55, 1.0), 0.5)  # the floor point is now at col 25, z = 0.5
    np.testing.assert_allclose(occ.ray_points[0], [1.05 + 0.5 * 3.0, 2.55, 0.5])
    occ.integrate_view(POSE)  # z_i = 1 - 0.5 i/15 <= 0.7 from i = 9; i <= 13
    assert np.nonzero(occ.free[25])[0].tolist() == list(range(19, 24))


def test_points_outside_the_grid_are_counted_not_used() -> None:
    occ = OccupancyMap(GRID, RaycastConfig())
    occ.set_points(np.array([[-1.0, 1.0, 1.0], [1.0, 9.0, 1.0], [0.05, 0.05, 1.0]]))
    assert occ.points_outside == 2 and occ.counts.sum() == 1


def test_occupancy_grid_message() -> None:
    occ = OccupancyMap(GRID, RaycastConfig())
    occ.set_points(_points_in_cell(3, 7, 5))
    msg = occ.to_msg(Header(1, 5, "map"))
    assert (msg.width, msg.height, msg.resolution_m, msg.origin_xy) == (50, 50, 0.1, (0.0, 0.0))
    assert msg.data.shape == (2500,) and msg.data[3 * 50 + 7] == 100  # row-major, row = y


def test_visited_square_is_70_cm() -> None:
    geo = GridGeometry.from_config(GRID)
    vm = VisitedMap(geo, 0.7, 0.5)
    assert vm.mark(DronePose(2.05, 2.05, 1.0, 0.3))
    assert vm.visited.sum() == 49  # 7 x 7 cells of 10 cm
    rows, cols = np.nonzero(vm.visited)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (17, 23, 17, 23)
    assert not vm.mark(DronePose(2.05, 2.05, 1.0, 2.0))  # yaw does not matter: axis aligned
    vm.mark(DronePose(0.0, 0.0, 1.0, 0.0))  # clipped at the grid's corner
    assert vm.visited[:4, :4].all() and vm.visited.sum() == 49 + 16
    assert vm.to_msg(Header(0, 0, "map")).cells.shape == (65, 2)


@given(st.floats(-1.0, 6.0), st.floats(-1.0, 6.0), st.floats(0.15, 1.5))
def test_visited_fast_path_equals_the_definition(x: float, y: float, side: float) -> None:
    geo = GridGeometry.from_config(GRID)
    rs, cs = square_slices(geo, x, y, side)
    fast = np.zeros(geo.shape, dtype=bool)
    fast[rs, cs] = True
    ref = visited_square(geo, x, y, side)
    xs, ys = geo.centres()
    tie = np.isclose(np.abs(xs - x), side / 2) | np.isclose(np.abs(ys - y), side / 2)
    assert ((fast == ref) | tie).all()


def _free_cell_map(row: int, col: int) -> OccupancyMap:
    occ = OccupancyMap(GRID, RaycastConfig())
    occ.free[row, col] = True
    return occ


@given(st.integers(5, 44), st.integers(5, 44), st.floats(0.5, 2.0), st.floats(1.0, 4.0),
       st.floats(1.0, 4.0))
def test_rescale_maps_cells_where_they_belong(row: int, col: int, factor: float, fx: float,
                                               fy: float) -> None:
    occ = _free_cell_map(row, col)
    geo = occ.geometry
    occ.rescale((fx, fy, 0.0), factor)
    px, py = geo.centre_of(row, col)
    qx, qy = fx + factor * (px - fx), fy + factor * (py - fy)
    r, c = geo.cell_of(qx, qy)
    if geo.inside(r, c):
        assert occ.free[r, c]
    # nothing appears far from the mapped cell: the image of one cell spans < factor + 1 cells
    rows, cols = np.nonzero(occ.free)
    if len(rows):
        assert np.abs(rows - r).max() <= math.ceil(factor) + 1
        assert np.abs(cols - c).max() <= math.ceil(factor) + 1


def test_rescale_moves_obstacles_and_free_space_together() -> None:
    occ = OccupancyMap(GRID, FOV)
    occ.set_points(_wall(30, range(20, 31)))
    occ.integrate_view(DronePose(1.05, 2.55, 1.0, 0.0))
    occ.rescale((1.0, 2.55, 1.0), 0.5)  # the map was twice too large
    assert occ.obstacle[25, 20] and not occ.obstacle[25, 30]  # 2 m -> 1 m from the drone
    assert occ.free[25, 10:20].all() and not occ.free[25, 20:].any()
    np.testing.assert_allclose(occ.points[:, 0], 1.0 + 0.5 * (3.05 - 1.0))
    np.testing.assert_allclose(occ.points[:, 2], 1.0)  # z about the fixed point's z
