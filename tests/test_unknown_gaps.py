"""``unknown_gaps``: unknown seams the planner may cross (issue 11), against a brute-force
definition (a cell stays unknown iff some (w+1) x (w+1) window of unknown cells, the outside
counted as unknown, holds it) and on small cases with exact answers."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from monoexplore.explore import Planner
from monoexplore.explore.config import ExploreConfig, TargetConfig
from monoexplore.explore.occupancy import unknown_gaps


def brute_force(unknown: np.ndarray, obstacle: np.ndarray, w: int) -> np.ndarray:
    h, wd = unknown.shape
    pad = np.pad(unknown, w + 1, constant_values=True)
    kept = np.zeros_like(pad)
    for r in range(pad.shape[0] - w):
        for c in range(pad.shape[1] - w):
            if pad[r:r + w + 1, c:c + w + 1].all():
                kept[r:r + w + 1, c:c + w + 1] = True
    kept = kept[w + 1:w + 1 + h, w + 1:w + 1 + wd]
    near = np.zeros_like(obstacle)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= np.roll(np.pad(obstacle, 1), (dr, dc), axis=(0, 1))[1:-1, 1:-1]
    thin = unknown & ~kept & ~near
    out = np.zeros_like(thin)
    seen = np.zeros_like(thin)
    for r0, c0 in zip(*np.nonzero(thin), strict=True):  # flood fill each 8-connected seam
        if seen[r0, c0]:
            continue
        todo, cells = [(r0, c0)], []
        seen[r0, c0] = True
        while todo:
            r, c = todo.pop()
            cells.append((r, c))
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < h and 0 <= cc < wd and thin[rr, cc] and not seen[rr, cc]:
                        seen[rr, cc] = True
                        todo.append((rr, cc))
        if len(cells) >= 5:
            for r, c in cells:
                out[r, c] = True
    return out


@settings(max_examples=60, deadline=None)
@given(arrays(np.bool_, (9, 11)), arrays(np.bool_, (9, 11)), st.integers(1, 3))
def test_matches_the_brute_force_definition(unknown, obstacle, w) -> None:
    unknown = unknown & ~obstacle
    assert np.array_equal(unknown_gaps(unknown, obstacle, w), brute_force(unknown, obstacle, w))


def test_a_one_cell_seam_between_proven_cells_is_a_gap_a_wider_one_is_not() -> None:
    unknown = np.zeros((8, 8), bool)
    unknown[:, 3] = True  # a seam one cell wide, across the whole grid
    none = np.zeros_like(unknown)
    gaps = unknown_gaps(unknown, none, 1)
    assert gaps[:, 3].all() and gaps.sum() == 8
    edge = np.zeros_like(unknown)
    edge[0, :] = True  # the grid's last row: unknown continues outside, so it is no seam
    assert not unknown_gaps(edge, none, 1).any()
    unknown[:, 4] = True  # two cells wide: could hide something 0.2 m across
    assert not unknown_gaps(unknown, none, 1).any()
    assert unknown_gaps(unknown, none, 2)[2:-2, 3:5].all()
    assert not unknown_gaps(unknown, none, 0).any()


def test_an_obstacles_rim_stays_unknown() -> None:
    unknown = np.zeros((7, 7), bool)
    obstacle = np.zeros_like(unknown)
    obstacle[3, 3] = True
    unknown[2:5, 2:5] = True
    unknown[3, 3] = False  # the obstacle cell; its ring of eight unknown cells is no gap
    assert not unknown_gaps(unknown, obstacle, 1).any()
    single = np.zeros_like(unknown)
    single[1, 5] = True  # a lone unknown cell in proven floor: a thin plain pillar's remnant?
    assert not unknown_gaps(single, obstacle, 1).any()
    single[1, 1:6] = True  # five in a row: a seam
    assert unknown_gaps(single, obstacle, 1)[1, 1:6].all()
    single[1, 1] = False  # four: could be what is left of a pillar 0.3 m across
    assert not unknown_gaps(single, obstacle, 1).any()


def test_the_planner_crosses_seams_but_the_published_grid_keeps_them_unknown() -> None:
    pl = Planner(ExploreConfig())
    occ = pl.occupancy
    occ.free[:] = True
    r = occ.geometry.height // 2
    occ.free[r, :] = False  # one unknown row across the grid
    occ.version += 1
    maps = pl.maps()
    c = occ.geometry.width // 2
    assert maps.known_free[r, c] and maps.dist_unk_m[r, c] > 1.0
    assert occ.unknown[r, c]  # the grid itself is unchanged
    off = Planner(ExploreConfig(targets=TargetConfig(unknown_gap_cells=0)))
    off.occupancy.free[:] = occ.free
    off.occupancy.version += 1
    m0 = off.maps()
    assert not m0.known_free[r, c] and m0.dist_unk_m[r, c] == 0.0
