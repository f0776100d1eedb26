"""Bresenham rays (thesis Algorithm 2) against an exact-rational reference, the ray table, and
the 3-D point rays built on the same lines."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.explore.grid import GridGeometry
from monoexplore.explore.raycast import (
    bresenham_fan,
    bresenham_line,
    fov_offsets_deg,
    line_offsets,
    point_ray_free_cells,
    points_in_view,
    ray_table,
)


def reference_line(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """Independent reference: step the major axis; the minor coordinate is the exact line's
    value rounded to the nearest integer, exact halves rounded towards the start."""
    dx, dy = x1 - x0, y1 - y0
    n = max(abs(dx), abs(dy))
    out = []
    for i in range(n + 1):
        t = Fraction(i, n) if n else Fraction(0)
        fx, fy = x0 + t * dx, y0 + t * dy

        def near(v: Fraction, towards: int) -> int:
            lo = math.floor(v)
            frac = v - lo
            if frac == Fraction(1, 2):
                return lo if towards < v else lo + 1
            return lo + (1 if frac > Fraction(1, 2) else 0)

        out.append((near(fx, x0), near(fy, y0)))
    return out


def test_algorithm_2_worked_example() -> None:
    assert bresenham_line(0, 0, 5, 2) == [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2), (5, 2)]


def test_every_line_in_a_window_matches_the_reference() -> None:
    for x1 in range(-7, 8):
        for y1 in range(-7, 8):
            ref = reference_line(0, 0, x1, y1)
            assert bresenham_line(0, 0, x1, y1) == ref, (x1, y1)
            assert [tuple(p) for p in line_offsets(x1, y1).tolist()] == ref, (x1, y1)


@given(st.integers(-40, 40), st.integers(-40, 40), st.integers(-40, 40), st.integers(-40, 40))
def test_lines_are_8_connected_and_within_half_a_cell(x0: int, y0: int, x1: int, y1: int) -> None:
    line = bresenham_line(x0, y0, x1, y1)
    assert line[0] == (x0, y0) and line[-1] == (x1, y1)
    assert len(line) == max(abs(x1 - x0), abs(y1 - y0)) + 1
    steps = np.diff(np.array(line), axis=0)
    assert (np.abs(steps) <= 1).all()
    assert line == reference_line(x0, y0, x1, y1)
    length = math.hypot(x1 - x0, y1 - y0)
    if length:
        for x, y in line:  # distance of each cell centre from the true line
            cross = abs((x1 - x0) * (y0 - y) - (x0 - x) * (y1 - y0)) / length
            # minor-axis error <= 1/2 cell, i.e. perpendicular error <= (1/2) n / length
            assert cross <= 0.5 * max(abs(x1 - x0), abs(y1 - y0)) / length + 1e-9


def test_ray_table_holds_algorithm_2_lines_padded_outside() -> None:
    table = ray_table(30)
    for k in (0, 17, 45, 90, 133, 180, 226, 270, 301, 359):
        a = math.radians(k)
        ex, ey = round(30 * math.cos(a)), round(30 * math.sin(a))
        line = bresenham_line(0, 0, ex, ey)
        got = list(zip(table.dcol[k, : len(line)].tolist(), table.drow[k, : len(line)].tolist(),
                       strict=True))
        assert got == line
        assert (np.abs(table.dcol[k, len(line):]) > 10**5).all()


def test_fov_has_one_ray_per_degree() -> None:
    offs = fov_offsets_deg(80.0, 1.0)
    assert len(offs) == 81 and offs[0] == -40 and offs[-1] == 40
    assert len(fov_offsets_deg(80.0, 2.0)) == 41


@given(st.integers(0, 60), st.integers(0, 60),
       st.lists(st.tuples(st.integers(-30, 90), st.integers(-30, 90)), min_size=1, max_size=8))
def test_fan_lines_are_algorithm_2_lines(r0: int, c0: int, ends: list[tuple[int, int]]) -> None:
    rows, cols, n = bresenham_fan((r0, c0), np.array(ends))
    for k, (r1, c1) in enumerate(ends):
        assert n[k] == max(abs(r1 - r0), abs(c1 - c0))
        got = list(zip(rows[k, : n[k] + 1].tolist(), cols[k, : n[k] + 1].tolist(), strict=True))
        assert got == bresenham_line(r0, c0, r1, c1)


def test_points_in_view_is_the_camera_wedge() -> None:
    pts = np.array([[3.0, 0.0, 0.0],  # ahead, 18.4 deg down
                    [3.0, 2.6, 1.0],  # 40.9 deg left: outside the 40 deg half-angle
                    [3.0, 2.4, 1.0],  # 38.7 deg left
                    [-3.0, 0.0, 1.0],  # behind
                    [1.0, 0.0, 0.0],  # 45 deg down: below the 30 deg half-angle
                    [0.0, 0.0, 0.0]])  # straight below the camera
    got = points_in_view(pts, (0.0, 0.0, 1.0), 0.0, 40.0, 30.0, None)
    assert got.tolist() == [True, False, True, False, False, False]
    turned = points_in_view(pts, (0.0, 0.0, 1.0), math.pi, 40.0, 30.0, None)  # wraps +-pi
    assert turned.tolist() == [False, False, False, True, False, False]
    assert not points_in_view(pts, (0.0, 0.0, 1.0), 0.0, 40.0, 30.0, 2.9)[0]


def test_point_ray_free_cells_exact_small_case() -> None:
    geo = GridGeometry(20, 5, 0.1, (0.0, 0.0))
    height = np.full(geo.shape, -np.inf)
    cam, end = (0.05, 0.25, 1.0), np.array([[1.05, 0.25, 0.0]])  # cell (2, 0) -> (2, 10)
    rows, cols, z = point_ray_free_cells(height, geo, cam, end, 0.5, 0.1, 1)
    assert set(rows.tolist()) == {2} and cols.tolist() == [5, 6, 7, 8, 9]  # z_i = 1 - i/10
    np.testing.assert_allclose(z, [0.5, 0.4, 0.3, 0.2, 0.1])  # the height it crossed each at
    height[2, 8] = 0.3  # something 0.3 m tall: the ray is at 0.2 m there and stops
    rows, cols, _ = point_ray_free_cells(height, geo, cam, end, 0.5, 0.1, 1)
    assert cols.tolist() == [5, 6, 7]
    far = np.array([[3.05, 0.25, 0.0]])  # beyond the grid's edge at col 19: blocked there
    rows, cols, _ = point_ray_free_cells(np.full(geo.shape, -np.inf), geo, cam, far, 0.5, 0.1,
                                         0)
    assert cols.tolist() == list(range(15, 20))  # z_i = 1 - i/30 <= 0.5 from i = 15
