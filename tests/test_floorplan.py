"""True floor plans (rasterization, frames) and the exact room geometry behind them."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monoexplore.world import room_from_dict
from monoexplore.world.floorplan import (
    apply_transform,
    make_transform_2d,
    rasterize_room,
    world_to_map_transform,
)
from monoexplore.world.geometry import (
    distance_to_surfaces,
    footprint_contains,
    point_in_polygon,
    polygon_self_intersects,
    signed_area,
    surface_height_below,
)

# A non-axis-aligned pentagon, so that no wall lies on grid lines.
PENTAGON = [[0.13, 0.21], [5.07, 0.42], [5.93, 3.11], [3.02, 4.87], [0.31, 3.66]]


def room(obstacles=(), outline=PENTAGON, walls=(), start=(1.2, 1.3), ceiling=2.7):
    return room_from_dict(
        {"version": 1, "name": "fp", "ceiling": ceiling, "outline": [list(p) for p in outline],
         "walls": list(walls), "obstacles": list(obstacles), "start": {"position": list(start)}}
    )  # fmt: skip


BOX = {"type": "box", "center": [3.1, 2.2], "size": [1.3, 0.7], "height": 0.75, "yaw": 0.4,
       "texture": "wood"}  # fmt: skip


def test_free_area_is_polygon_minus_box_within_boundary_cells():
    """Cells no boundary passes through are entirely inside or outside, so the area error is
    at most (number of boundary cells) x cell area."""
    r = room([BOX])
    for res in (0.1, 0.05, 0.02):
        plan = rasterize_room(r, res)
        expected = signed_area(PENTAGON) - 1.3 * 0.7
        error = abs(plan.free.sum() * res**2 - expected)
        assert error <= plan.surface.sum() * res**2
        assert error < 0.02 * expected


def test_layers_are_consistent_and_read_only():
    plan = rasterize_room(room([BOX]), 0.05)
    assert plan.inside.shape == plan.occupied.shape == plan.surface.shape == plan.shape
    assert not np.any(plan.free & plan.occupied)
    assert np.all(plan.occupied[~plan.inside])
    assert np.all(plan.textured_surface <= plan.surface)
    with pytest.raises(ValueError):
        plan.occupied[0, 0] = False


def test_grid_covers_outline_plus_margin():
    plan = rasterize_room(room(), 0.1, margin_m=0.5)
    xs, ys = zip(*PENTAGON, strict=True)
    assert plan.origin_xy == pytest.approx((min(xs) - 0.5, min(ys) - 0.5))
    h, w = plan.shape
    assert w * 0.1 >= max(xs) - min(xs) + 1.0 > (w - 1) * 0.1
    assert h * 0.1 >= max(ys) - min(ys) + 1.0 > (h - 1) * 0.1
    assert not plan.inside[0].any() and not plan.inside[:, 0].any()


def test_obstacle_below_the_flight_slice_is_not_occupied():
    rug = {"type": "box", "center": [3.0, 2.0], "size": [1.5, 1.0], "height": 0.1,
           "texture": "fabric"}  # fmt: skip
    r = room([rug])
    plan = rasterize_room(r, 0.05)
    empty = rasterize_room(room(), 0.05)
    assert np.array_equal(plan.occupied, empty.occupied)
    assert np.array_equal(plan.surface, empty.surface)
    low = rasterize_room(r, 0.05, z_min_m=0.05)
    assert low.free.sum() * 0.0025 == pytest.approx(empty.free.sum() * 0.0025 - 1.5, abs=0.1)
    at_limit = room([rug | {"height": 0.2}])  # reaches z_min exactly: not in the open slice
    assert np.array_equal(rasterize_room(at_limit, 0.05).occupied, empty.occupied)


def test_textured_and_plain_surfaces():
    square = [[0, 0], [4, 0], [4, 3], [0, 3]]
    cyl = {"type": "cylinder", "center": [3.0, 1.5], "radius": 0.3, "height": 2.0,
           "texture": "concrete"}  # fmt: skip
    plain_box = {"type": "box", "center": [1.0, 2.0], "size": [0.6, 0.6], "height": 1.0}
    r = room([cyl, plain_box], outline=square, walls=[{"edge": 0, "texture": "poster"}],
             start=(1.0, 0.8))  # fmt: skip
    plan = rasterize_room(r, 0.05)
    centres = plan.cell_centers()
    x, y = centres[..., 0], centres[..., 1]
    near_cyl = np.abs(np.hypot(x - 3.0, y - 1.5) - 0.3) <= 0.05 * math.sqrt(2) / 2 + 1e-9
    near_south = (np.abs(y) <= 0.05) & (x > -0.05) & (x < 4.05)
    assert np.all(plan.textured_surface <= (near_cyl | near_south))
    assert plan.textured_surface[near_cyl & plan.surface].all()
    box_cells = plan.surface & (np.abs(x - 1.0) < 0.4) & (np.abs(y - 2.0) < 0.4)
    assert box_cells.sum() >= 4 * 0.6 / 0.05 and not (box_cells & plan.textured_surface).any()
    north = plan.surface & (np.abs(y - 3.0) <= 0.05) & (x > 0.1) & (x < 3.9)
    assert north.sum() >= 3.8 / 0.05 - 1 and not (north & plan.textured_surface).any()


def test_surface_cells_are_exactly_those_the_walls_pass_through():
    """Complete: every point on a wall lies in a surface cell; tight: every surface cell
    centre is within half a cell diagonal of a wall or obstacle outline."""
    r = room([BOX])
    plan = rasterize_room(r, 0.05)
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    pts = []
    for i in range(r.n_edges):
        a, b = map(np.asarray, r.edge(i))
        pts.append(a + t * (b - a))
    corners = np.asarray(r.obstacles[0].corners())
    for k in range(4):
        pts.append(corners[k] + t * (corners[(k + 1) % 4] - corners[k]))
    rows, cols = plan.world_to_cell(np.concatenate(pts))
    assert plan.surface[rows, cols].all()
    c = plan.cell_centers()[plan.surface]
    z = np.full((len(c), 1), 0.5)  # below the box top: its sides count
    assert np.all(distance_to_surfaces(r, np.hstack([c, z])) <= 0.05 * math.sqrt(2) / 2 + 1e-9)


def test_axis_aligned_wall_on_a_grid_line_marks_one_row():
    square = [[0, 0], [4, 0], [4, 3], [0, 3]]
    plan = rasterize_room(room(outline=square, start=(1, 1)), 0.25, margin_m=0.5)
    # 17 cells along each 4 m side, 13 along each 3 m side, 4 corners shared; two rows per
    # wall (closed cells) would give about twice as many.
    assert plan.surface.sum() == 2 * 17 + 2 * 13 - 4


def test_rasterize_in_a_rotated_translated_frame():
    r = room([BOX])
    T = world_to_map_transform((1.2, 1.3), 0.7)  # map frame: take-off at (1.2, 1.3), yaw 0.7
    plan = rasterize_room(r, 0.05, transform=T, frame_id="map")
    assert plan.frame_id == "map"
    # The take-off point is the map origin; one metre ahead of it is map (1, 0).
    ahead = np.array([[1.2 + math.cos(0.7), 1.3 + math.sin(0.7)]])
    for world, in_map in (([[1.2, 1.3]], [[0.0, 0.0]]), (ahead, [[1.0, 0.0]])):
        rows, cols = plan.world_to_cell(np.asarray(world))
        expected = np.floor((np.asarray(in_map) - plan.origin_xy) / 0.05).astype(int)[0]
        assert (cols[0], rows[0]) == tuple(expected)
    # Every layer agrees with the world-frame geometry at the cell centres.
    world_centres = plan.cell_centers_world().reshape(-1, 2)
    assert np.array_equal(plan.inside.ravel(), point_in_polygon(world_centres, r.outline))
    assert plan.free.sum() == pytest.approx(rasterize_room(r, 0.05).free.sum(), rel=0.01)
    back = apply_transform(T, world_centres).reshape(*plan.shape, 2)
    assert np.allclose(back, plan.cell_centers())


def test_explicit_origin_and_shape():
    plan = rasterize_room(room(), 0.1, origin_xy=(-1.0, -2.0), shape=(40, 50))
    assert plan.shape == (40, 50) and plan.origin_xy == (-1.0, -2.0)
    centres = plan.cell_centers()
    assert centres[0, 0] == pytest.approx([-0.95, -1.95])
    assert centres[3, 7] == pytest.approx([-1.0 + 7.5 * 0.1, -2.0 + 3.5 * 0.1])
    rows, cols = plan.frame_to_cell(np.array([[-1.0, -2.0], [-0.96, -1.71], [4.0, 100.0]]))
    assert list(zip(rows, cols, strict=True)) == [(0, 0), (2, 0), (1020, 50)]
    assert list(plan.in_bounds(rows, cols)) == [True, True, False]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"resolution_m": 0.0},
        {"z_min_m": 2.5},
        {"margin_m": -1.0},
        {"transform": np.diag([2.0, 2.0, 1.0])},
        {"transform": np.diag([1.0, -1.0, 1.0])},
        {"shape": (0, 5)},
        {"origin_xy": (0.0, float("nan"))},
    ],
)
def test_bad_rasterize_arguments(kwargs):
    args = {"resolution_m": 0.1} | kwargs
    with pytest.raises(ValueError, match="rasterize_room"):
        rasterize_room(room(), **args)


# --- geometry ---------------------------------------------------------------------------------


def test_signed_area_and_self_intersection():
    square = [[0, 0], [2, 0], [2, 2], [0, 2]]
    assert signed_area(square) == 4.0 and signed_area(square[::-1]) == -4.0
    assert not polygon_self_intersects(square)
    assert not polygon_self_intersects(PENTAGON)
    assert polygon_self_intersects([[0, 0], [2, 2], [2, 0], [0, 2]])  # bow tie
    assert polygon_self_intersects([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 1]])  # touch
    assert polygon_self_intersects([[0, 0], [2, 0], [1, 0], [1, 1]])  # folds back on itself


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 7), st.floats(-1, 6)), min_size=1, max_size=40))
def test_point_in_polygon_matches_opencv(points):
    pts = np.asarray(points)
    contour = np.asarray(PENTAGON, np.float32).reshape(-1, 1, 2)
    ref = np.array([cv2.pointPolygonTest(contour, (float(x), float(y)), True) for x, y in pts])
    clear = np.abs(ref) > 1e-6  # the boundary itself may go either way
    assert np.array_equal(point_in_polygon(pts, PENTAGON)[clear], ref[clear] > 0)


def _surface_samples(r, step):
    """Points on every wall face and on the whole surface of every obstacle solid (top,
    sides, bottom), spaced <= step."""
    pts = []
    zs = np.linspace(0.0, r.ceiling, math.ceil(r.ceiling / step) + 1)
    for i in range(r.n_edges):
        a, b = map(np.asarray, r.edge(i))
        t = np.linspace(0, 1, math.ceil(np.linalg.norm(b - a) / step) + 1)
        xy = a + t[:, None] * (b - a)
        pts.append(np.column_stack([np.repeat(xy, len(zs), 0), np.tile(zs, len(xy))]))
    for o in r.obstacles:
        corners = np.asarray(o.corners())
        grid = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 41), np.linspace(-0.5, 0.5, 41)), -1)
        u = grid.reshape(-1, 2) * np.asarray(o.size)
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        top = np.asarray(o.center) + u @ np.array([[c, s], [-s, c]])
        pts.append(np.column_stack([top, np.full(len(top), o.height)]))
        # and its bottom face: a point below the floor under the box is nearest to it
        # (hypothesis found (3.0, 2.0, -0.5): 0.5 m exact, 0.54 m to the sides' samples)
        pts.append(np.column_stack([top, np.zeros(len(top))]))
        hz = np.linspace(0, o.height, math.ceil(o.height / step) + 1)
        for k in range(4):
            a, b = corners[k], corners[(k + 1) % 4]
            t = np.linspace(0, 1, math.ceil(np.linalg.norm(b - a) / step) + 1)
            xy = a + t[:, None] * (b - a)
            pts.append(np.column_stack([np.repeat(xy, len(hz), 0), np.tile(hz, len(xy))]))
    return np.concatenate(pts)


_ROOM_WITH_BOX = room([BOX])
_SAMPLES = _surface_samples(_ROOM_WITH_BOX, 0.02)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.5, 6.5), st.floats(-0.5, 5.5), st.floats(-0.5, 3.5)),
                min_size=1, max_size=20))  # fmt: skip
def test_distance_to_surfaces_matches_brute_force(points):
    """Sampled surface points are on the surfaces, so the brute-force minimum is >= the exact
    distance and exceeds it by at most the sampling's covering radius (step 2 cm in each of
    two surface directions: sqrt(2) x 1 cm)."""
    p = np.asarray(points)
    exact = distance_to_surfaces(_ROOM_WITH_BOX, p)
    box = _ROOM_WITH_BOX.obstacles[0]
    solid = footprint_contains(box, p[:, :2]) & (p[:, 2] >= 0) & (p[:, 2] <= box.height)
    assert np.all(exact[solid] == 0.0)  # inside the solid (sampling only covers its surface)
    p, exact = p[~solid], exact[~solid]
    brute = np.array([np.min(np.linalg.norm(_SAMPLES - q, axis=1)) for q in p])
    top_step = max(BOX["size"]) / 40  # the top-face grid is coarser than 2 cm
    assert np.all(brute >= exact - 1e-9)
    assert np.all(brute - exact <= math.hypot(0.01, max(0.01, top_step / 2)) + 1e-9)


def test_distance_to_surfaces_exact_cases():
    square = [[0, 0], [4, 0], [4, 3], [0, 3]]
    cyl = {"type": "cylinder", "center": [3.0, 1.5], "radius": 0.3, "height": 2.0}
    r = room([cyl], outline=square, start=(1, 1))
    p = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 3.7], [3.0, 1.5, 2.5], [2.0, 1.5, 1.0], [3, 1.5, 1]])
    expected = [1.0, math.hypot(1.0, 1.0), 0.5, 0.7, 0.0]
    assert distance_to_surfaces(r, p) == pytest.approx(expected)


def test_surface_height_below():
    cyl = {"type": "cylinder", "center": [1.0, 3.0], "radius": 0.3, "height": 2.7}
    low = BOX | {"height": 0.75}
    high = {"type": "box", "center": [3.1, 2.2], "size": [0.4, 0.4], "height": 1.2}
    r = room([low, high, cyl])
    xy = np.array([[2.0, 1.0], [3.1, 2.2], [3.1 + 0.55 * math.cos(0.4), 2.2 + 0.55 * math.sin(0.4)],
                   [1.2, 3.0], [10.0, 10.0]])  # fmt: skip
    assert surface_height_below(r, xy) == pytest.approx([0.0, 1.2, 0.75, 2.7, 0.0])


def test_make_transform_2d_inverse():
    T = make_transform_2d(1.0, 2.0, 0.5)
    p = np.array([[0.3, -0.2]])
    assert np.allclose(apply_transform(np.linalg.inv(T), apply_transform(T, p)), p)
    assert np.allclose(apply_transform(T, np.zeros((1, 2))), [[1.0, 2.0]])
