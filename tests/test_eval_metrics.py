"""DESIGN §5 evaluation metrics on small synthetic rooms with exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.errors import ConfigError
from monoexplore.eval.metrics import (
    EvaluationError,
    GridEvaluator,
    MetricsConfig,
    ate_rmse_m,
    coverage_curve,
    edt_clearance,
    exact_clearance,
    explorable_cells,
    grid_metrics,
    max_curve_gap_s,
    path_length_m,
    scale_error,
    world_to_map_xyz,
)
from monoexplore.messages import Header, OccupancyGrid
from monoexplore.world import room_from_dict
from monoexplore.world.floorplan import rasterize_room, world_to_map_transform

RES = 0.1
# A 4 m x 3 m room whose walls lie a quarter cell off the grid lines (x = 0.025 and 4.025,
# y = 0.025 and 3.025), so no floating-point rounding decides which cell holds a wall. With the
# take-off at (1, 1) facing east, map = world - (1, 1) and grids with origin (-1, -1) have
# their cell corners on world x, y = k * 0.1.
Q = 0.025
RECT = [[Q, Q], [4 + Q, Q], [4 + Q, 3 + Q], [Q, 3 + Q]]
START = (1.0, 1.0)
SHAPE = (31, 41)  # cols 0..40 = world x [0, 4.1), rows 0..30 = world y [0, 3.1)


def make_room(outline=RECT, walls=(), obstacles=(), start=START, yaw=0.0, wall_texture="poster"):
    return room_from_dict(
        {"version": 1, "name": "t", "outline": outline, "wall_texture": wall_texture,
         "walls": list(walls), "obstacles": list(obstacles),
         "start": {"position": list(start), "yaw": yaw}}
    )  # fmt: skip


def make_grid(values: np.ndarray, origin=(-1.0, -1.0), res=RES) -> OccupancyGrid:
    v = np.asarray(values, dtype=np.int8)
    return OccupancyGrid(Header(0, 0, "map"), res, v.shape[1], v.shape[0], origin, v.ravel())


def centres(shape, origin=(-1.0, -1.0), res=RES):
    """Map-frame cell centres (x, y), each (H, W)."""
    h, w = shape
    xs = origin[0] + (np.arange(w) + 0.5) * res
    ys = origin[1] + (np.arange(h) + 0.5) * res
    return np.meshgrid(xs, ys)


def world_centres(shape=SHAPE, origin=(-1.0, -1.0)):
    x, y = centres(shape, origin)
    return x + 1.0, y + 1.0


def rect_truth():
    """The room's layers on the SHAPE grid at origin (-1, -1), by hand (not with the code under
    test): centres 0.05 ... 3.95 x 0.05 ... 2.95 inside; the walls in cols 0, 40, rows 0, 30."""
    wx, wy = world_centres()
    inside = (wx > Q) & (wx < 4 + Q) & (wy > Q) & (wy < 3 + Q)
    surface = np.zeros(SHAPE, bool)
    surface[0, :] = surface[30, :] = surface[:, 0] = surface[:, 40] = True
    return inside, surface


def perfect_values():
    """The truth as an estimate: inside known free, the wall cells occupied."""
    inside, surface = rect_truth()
    v = np.full(inside.shape, -1)
    v[inside] = 0
    v[surface] = 100
    return v


# --- explorable cells -------------------------------------------------------------------------
def map_plan(room, shape=SHAPE, origin=(-1.0, -1.0)):
    T = world_to_map_transform(START, 0.0)
    return rasterize_room(room, RES, transform=T, origin_xy=origin, shape=shape)


def test_explorable_cells_of_a_rectangle_are_exact():
    """Exact clearance >= 0.26 m keeps centres with x in [0.35, 3.75], y in [0.35, 2.75]:
    35 x 25 cells. The raster (EDT) clearance is conservative by up to half a cell: it measures
    to the centre of the first outside cell minus 0.05 m, so x <= 3.65, y <= 2.65: 34 x 24."""
    room = make_room()
    plan = map_plan(room)
    wx, wy = world_centres()
    exact = explorable_cells(plan, (0.0, 0.0), 0.26, clearance_m=exact_clearance(room, plan))
    expected = (wx > 0.3) & (wx < 3.8) & (wy > 0.3) & (wy < 2.8)
    assert exact.sum() == 35 * 25
    np.testing.assert_array_equal(exact, expected)
    raster = explorable_cells(plan, (0.0, 0.0), 0.26)
    np.testing.assert_array_equal(raster, (wx > 0.3) & (wx < 3.7) & (wy > 0.3) & (wy < 2.7))


def test_edt_clearance_matches_exact_clearance_along_straight_walls():
    """With the walls on grid lines the raster clearance is exact away from corners."""
    room = make_room(outline=[[0, 0], [4, 0], [4, 3], [0, 3]])
    plan = rasterize_room(room, RES, origin_xy=(-0.5, -0.5), shape=(40, 50))
    exact, edt = exact_clearance(room, plan), edt_clearance(plan)
    row = 20  # world y = 1.55: the nearest wall is x = 0 or x = 4 for the cols below
    np.testing.assert_allclose(edt[row, 5:20], exact[row, 5:20], atol=1e-12)
    np.testing.assert_allclose(exact[row, 5:10], [0.05, 0.15, 0.25, 0.35, 0.45], atol=1e-12)
    assert np.all(edt[~plan.free] == 0) and np.all(exact[~plan.free] == 0)


def corridor_room(width: float):
    y0, y1 = 1.0 - width / 2, 1.0 + width / 2
    outline = [[0, 0], [2, 0], [2, y0], [2.5, y0], [2.5, 0], [4.5, 0], [4.5, 2], [2.5, 2],
               [2.5, y1], [2, y1], [2, 2], [0, 2]]  # fmt: skip
    return make_room(outline=outline)


@pytest.mark.parametrize("connectivity", [4, 8])
def test_pocket_behind_a_too_narrow_corridor_is_not_explorable(connectivity):
    """Two 2 m x 2 m rooms joined by a corridor: 0.40 m wide (< the 0.52 m hull) cuts the right
    room off; 0.80 m wide joins it."""
    cfg = MetricsConfig(connectivity=connectivity)
    for width, reachable in ((0.4, False), (0.8, True)):
        room = corridor_room(width)
        truth = GridEvaluator(room, START, 0.0, cfg).truth(make_grid(np.full((20, 45), -1)))
        wx = truth.plan.cell_centers()[..., 0] + 1.0
        clear = exact_clearance(room, truth.plan)
        assert np.any(truth.plan.free & (wx > 2.6) & (clear >= 0.26))  # the pocket is there
        assert truth.explorable[wx > 2.6].any() == reachable
        assert truth.explorable[wx < 1.8].any()


def test_four_connectivity_never_reaches_more_than_eight():
    room = corridor_room(0.6)
    grid = make_grid(np.full((20, 45), -1))
    e4 = GridEvaluator(room, START, 0.0, MetricsConfig(connectivity=4)).truth(grid).explorable
    e8 = GridEvaluator(room, START, 0.0, MetricsConfig(connectivity=8)).truth(grid).explorable
    assert e4.sum() > 0 and not np.any(e4 & ~e8)


def test_low_obstacles_are_outside_the_flight_slice():
    """A 0.1 m high mat is flown over (its footprint stays explorable); a 0.75 m desk is not."""
    box = {"type": "box", "center": [2.5, 1.5], "size": [0.6, 0.6], "yaw": 0.0}
    for height, blocked in ((0.1, False), (0.75, True)):
        room = make_room(obstacles=[{**box, "height": height}])
        truth = GridEvaluator(room, START, 0.0).truth(make_grid(perfect_values()))
        r, c = truth.offset
        assert bool(truth.explorable[r + 15, c + 25]) != blocked  # centre world (2.55, 1.55)


def test_start_outside_the_room_is_a_clear_error():
    with pytest.raises(EvaluationError, match="start"):
        explorable_cells(map_plan(make_room()), (-0.9, -0.9), 0.26)
    with pytest.raises(EvaluationError, match="connectivity"):
        explorable_cells(map_plan(make_room()), (0.0, 0.0), 0.26, connectivity=6)


# --- grid metrics -----------------------------------------------------------------------------
def test_perfect_grid_scores_one_everywhere():
    m = grid_metrics(make_grid(perfect_values()), make_room(), START, 0.0)
    assert (m.coverage, m.free_precision, m.occupied_precision, m.occupied_recall) == (1, 1, 1, 1)
    assert (m.explorable_cells, m.textured_surface_cells) == (35 * 25, 2 * 41 + 2 * 29)


def test_half_explored_grid_has_half_coverage():
    """Known free only west of x = 2: 17 of E's 35 columns (x = 0.35 ... 1.95)."""
    v = perfect_values()
    wx, _ = world_centres()
    v[(v == 0) & (wx > 2.0)] = -1
    m = grid_metrics(make_grid(v), make_room(), START, 0.0)
    assert m.coverage == pytest.approx(17 / 35, abs=1e-12)
    assert m.free_precision == 1.0


def test_free_cells_outside_the_room_count_against_free_precision():
    inside, surface = rect_truth()
    v = np.pad(perfect_values(), ((0, 10), (0, 0)), constant_values=0)  # 10 rows beyond y = 3.1
    m = grid_metrics(make_grid(v), make_room(), START, 0.0)
    n_true = int((inside & ~surface).sum())
    assert m.estimated_free_cells == n_true + 10 * 41
    assert m.free_precision == pytest.approx(n_true / (n_true + 10 * 41), abs=1e-12)


def test_occupied_cells_far_from_surfaces_count_against_precision():
    v = perfect_values()
    n_true = int((v == 100).sum())
    v[10, 10:20] = 100  # world y = 1.05, x in [1.05, 1.95]: ~1 m from every wall
    m = grid_metrics(make_grid(v), make_room(), START, 0.0)
    assert m.occupied_precision == pytest.approx(n_true / (n_true + 10), abs=1e-12)
    assert m.occupied_recall == 1.0


def test_surface_tolerance_is_015_m_between_cell_centres():
    """An occupied cell one cell (0.10 m) or one diagonal (0.14 m) from a wall cell is right;
    two (0.20 m) or three (0.30 m) cells away it is wrong."""
    for k, precision in {1: 1.0, 2: 0.0, 3: 0.0}.items():
        v = np.full(SHAPE, -1)
        v[15, k] = 100  # col 0 holds the west wall
        m = grid_metrics(make_grid(v), make_room(), START, 0.0)
        assert m.occupied_precision == precision, k
    v = np.full(SHAPE, -1)
    v[2, 2] = 100  # diagonal neighbour of cell (1, 1), itself 0.1 m from both walls
    assert grid_metrics(make_grid(v), make_room(), START, 0.0).occupied_precision == 0.0
    v[2, 2], v[1, 1] = -1, 100
    assert grid_metrics(make_grid(v), make_room(), START, 0.0).occupied_precision == 1.0


def test_obstacle_footprints_are_true_surface_for_precision():
    """Points on a desk top fill its footprint; they are right, not false obstacles."""
    desk = {"type": "box", "center": [2.5, 1.5], "size": [1.0, 1.0], "height": 0.75}
    v = np.full(SHAPE, -1)
    v[10:20, 20:30] = 100  # centres world x, y in [2.05, 2.95] x [1.05, 1.95]
    m = grid_metrics(make_grid(v), make_room(obstacles=[desk]), START, 0.0)
    assert m.occupied_precision == 1.0
    assert grid_metrics(make_grid(v), make_room(), START, 0.0).occupied_precision == 0.0


def test_plain_walls_are_left_out_of_recall():
    """Only the south wall (edge 0) has a poster: seeing it alone is full recall; seeing only
    the plain west wall is full precision and zero recall; an all-plain room has no recall."""
    room = make_room(wall_texture="plain", walls=[{"edge": 0, "texture": "poster"}])
    south, west = np.full(SHAPE, -1), np.full(SHAPE, -1)
    south[0, :] = 100
    west[3:, 0] = 100  # >= 0.3 m from the south wall's cells
    m = grid_metrics(make_grid(south), room, START, 0.0)
    assert (m.occupied_precision, m.occupied_recall, m.textured_surface_cells) == (1.0, 1.0, 41)
    m = grid_metrics(make_grid(west), room, START, 0.0)
    assert (m.occupied_precision, m.occupied_recall) == (1.0, 0.0)
    m = grid_metrics(make_grid(south), make_room(wall_texture="plain"), START, 0.0)
    assert m.occupied_recall is None and m.textured_surface_cells == 0


def test_missing_quantities_are_none_not_zero():
    m = grid_metrics(make_grid(np.full(SHAPE, -1)), make_room(), START, 0.0)
    assert m.coverage == 0.0
    assert m.free_precision is None and m.occupied_precision is None
    assert m.occupied_recall == 0.0


def test_thresholds_classify_like_the_exploration_grid():
    """One point in a cell (eq. 5.3: value 10) is known free; two (40) are an obstacle."""
    v = perfect_values()
    v[v == 0] = 10
    v[v == 100] = 40
    m = grid_metrics(make_grid(v), make_room(), START, 0.0)
    assert (m.coverage, m.occupied_precision, m.occupied_recall) == (1.0, 1.0, 1.0)
    m = grid_metrics(make_grid(v), make_room(), START, 0.0, MetricsConfig(occupied_threshold=50))
    assert m.occupied_precision is None


def test_rotated_takeoff_puts_the_room_in_the_right_cells():
    """Take-off at (1, 1) facing north (yaw pi/2): map x = world y - 1, map y = 1 - world x. A
    grid drawn in that frame is perfect; the same grid read as if yaw were 0 is half wrong."""
    origin, yaw = (-1.5, -3.5), math.pi / 2
    x, y = centres((50, 50), origin)
    wx, wy = 1.0 - y, 1.0 + x
    v = np.where((wx > Q) & (wx < 4 + Q) & (wy > Q) & (wy < 3 + Q), 0, -1)
    m = grid_metrics(make_grid(v, origin), make_room(yaw=yaw), START, yaw)
    assert (m.coverage, m.free_precision) == (1.0, 1.0)
    # yaw 0 puts the room at map [-0.975, 3.025] x [-0.975, 2.025]: 30 x 20 of the 30 x 40
    # cells drawn for yaw pi/2 fall inside it.
    unrotated = grid_metrics(make_grid(v, origin), make_room(), START, 0.0)
    assert unrotated.free_precision == pytest.approx(600 / 1200, abs=1e-12)
    wall = np.full((50, 50), -1)
    wall[10, 34] = 100  # centre map (1.95, -2.45) = world (3.45, 2.95): by the north wall
    assert (x[10, 34], y[10, 34]) == pytest.approx((1.95, -2.45))
    m = grid_metrics(make_grid(wall, origin), make_room(yaw=yaw), START, yaw)
    assert m.occupied_precision == 1.0
    # read with yaw 0 that cell is world (2.95, -1.45): outside, 1.5 m from any wall
    assert grid_metrics(make_grid(wall, origin), make_room(), START, 0.0).occupied_precision == 0


def test_a_grid_smaller_than_the_room_is_scored_against_the_whole_room():
    """A grid over the west half only (x < 2), all known free but its walls: E is the whole
    room's, so coverage is 17 / 35 columns. Recall: of the 140 textured cells, south row
    cols 0-20 (col 20 is 0.1 m from col 19), west col rows 1-30 and row 30 col 1: 52."""
    v = np.zeros((31, 20))
    v[0, :] = v[:, 0] = 100
    m = grid_metrics(make_grid(v), make_room(), START, 0.0)
    assert m.coverage == pytest.approx(17 / 35, abs=1e-12)
    assert m.explorable_cells == 35 * 25
    assert m.occupied_recall == pytest.approx(52 / 140, abs=1e-12)


def test_grid_on_an_offset_lattice():
    """Cell corners on x = -1.03 + k 0.1: every cell whose centre is in the room known free is
    full coverage and perfect free precision, whatever the lattice."""
    origin = (-1.03, -1.07)
    wx, wy = world_centres((32, 42), origin)
    v = np.where((wx > Q) & (wx < 4 + Q) & (wy > Q) & (wy < 3 + Q), 0, -1)
    m = grid_metrics(make_grid(v, origin), make_room(), START, 0.0)
    assert (m.coverage, m.free_precision) == (1.0, 1.0)


def test_evaluator_caches_the_truth_per_grid_geometry():
    ev = GridEvaluator(make_room(), START, 0.0)
    a, b = make_grid(perfect_values()), make_grid(np.full(SHAPE, -1))
    assert ev.truth(a) is ev.truth(b)
    assert ev.truth(make_grid(np.full((31, 42), -1))) is not ev.truth(a)
    assert coverage_curve([(0.0, b), (5.0, a)], ev) == [(0.0, 0.0), (5.0, 1.0)]


def test_bad_grids_and_configs_are_clear_errors():
    g = make_grid(perfect_values())
    bad = OccupancyGrid(g.header, RES, 42, 31, g.origin_xy, g.data)
    with pytest.raises(EvaluationError, match="1271 values"):
        grid_metrics(bad, make_room(), START, 0.0)
    with pytest.raises(EvaluationError, match=r"-1 \(unknown\) or 0-100"):
        grid_metrics(make_grid(np.full((3, 3), -5)), make_room(), START, 0.0)
    with pytest.raises(ConfigError, match="free_threshold"):
        MetricsConfig(free_threshold=60, occupied_threshold=33)
    with pytest.raises(ConfigError, match="connectivity"):
        MetricsConfig(connectivity=6)


# --- trajectories and scalars ---------------------------------------------------------------
def test_ate_of_a_known_offset_is_the_offset():
    true_world = np.array([[1.0, 1.0, 1.0], [2.0, 1.0, 1.2], [3.0, 2.0, 0.8]])
    est_map = world_to_map_xyz(true_world, START, 0.0) + np.array([0.3, 0.4, 0.0])
    assert ate_rmse_m(est_map, true_world, START, 0.0) == pytest.approx(0.5, abs=1e-12)


def test_ate_uses_the_takeoff_pose_and_fits_nothing():
    """Facing north from (1, 2): world (1, 3) is 1 m straight ahead, map (1, 0)."""
    true_world = np.array([[1.0, 3.0, 1.0], [0.0, 2.0, 1.0]])
    est_map = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    assert ate_rmse_m(est_map, true_world, (1.0, 2.0), math.pi / 2) == pytest.approx(0, abs=1e-12)
    # A scaled estimate is not rescaled: the error stays.
    scaled = 2 * est_map
    expected = np.sqrt(np.mean(np.sum(est_map**2, axis=1)))
    assert ate_rmse_m(scaled, true_world, (1.0, 2.0), math.pi / 2) == pytest.approx(expected)
    assert ate_rmse_m(np.zeros((0, 3)), np.zeros((0, 3)), START, 0.0) is None
    with pytest.raises(EvaluationError, match="paired"):
        ate_rmse_m(est_map[:1], true_world, START, 0.0)


@given(
    st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi),
    st.lists(st.tuples(st.floats(-9, 9), st.floats(-9, 9), st.floats(0, 3)), min_size=2,
             max_size=6),
)  # fmt: skip
def test_world_to_map_is_rigid_and_puts_the_takeoff_at_the_origin(x0, y0, yaw, pts):
    p = np.array(pts)
    q = world_to_map_xyz(p, (x0, y0), yaw)
    np.testing.assert_allclose(q[:, 2], p[:, 2])
    d = np.linalg.norm(p[1:] - p[:-1], axis=1)
    np.testing.assert_allclose(np.linalg.norm(q[1:] - q[:-1], axis=1), d, atol=1e-9)
    np.testing.assert_allclose(world_to_map_xyz([[x0, y0, 0.0]], (x0, y0), yaw), 0, atol=1e-9)
    ahead = world_to_map_xyz([[x0 + math.cos(yaw), y0 + math.sin(yaw), 0.0]], (x0, y0), yaw)
    np.testing.assert_allclose(ahead, [[1.0, 0.0, 0.0]], atol=1e-9)


def test_path_length_and_scale_error():
    assert path_length_m(np.array([[0, 0, 0], [3, 4, 0], [3, 4, 2]])) == pytest.approx(7.0)
    assert path_length_m(np.array([[1.0, 2.0, 3.0]])) == 0.0
    assert scale_error(1.1, 1.0) == pytest.approx(0.1)
    assert scale_error(0.5, 2.0) == pytest.approx(0.75)
    assert scale_error(None, 1.0) is None
    with pytest.raises(EvaluationError, match="true_scale"):
        scale_error(1.0, 0.0)
    with pytest.raises(EvaluationError, match=r"\(N, 3\)"):
        path_length_m(np.zeros((4, 2)))


def test_max_curve_gap():
    assert max_curve_gap_s([(0.0, 0.0), (8.0, 0.3), (12.0, 0.5)], 25.0) == pytest.approx(13.0)
    assert max_curve_gap_s([], 4.0) == 4.0
