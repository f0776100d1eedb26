"""Bresenham rays (thesis Algorithm 2) against an exact-rational reference, and the ray table."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.explore.raycast import (
    bresenham_line,
    fov_offsets_deg,
    line_offsets,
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
