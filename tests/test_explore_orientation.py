"""Target orientation (thesis Algorithm 5, eq. 5.9) and rotation direction (Algorithm 6)."""

from __future__ import annotations

import numpy as np

from monoexplore.explore.grid import GridGeometry
from monoexplore.explore.orientation import (
    OrientationKind,
    choose_orientation,
    fallback_orientation,
    good_orientations,
    rotation_direction,
    translation_direction,
    window_counts,
)
from monoexplore.explore.raycast import lines_of_sight_hit, table_for
from monoexplore.messages import Direction, Rotation


def _valid(*ranges: tuple[int, int]) -> np.ndarray:
    v = np.zeros(360, dtype=bool)
    for lo, hi in ranges:
        v[np.arange(lo, hi + 1) % 360] = True
    return v


def test_window_counts_are_the_two_halves() -> None:
    count_l, count_r = window_counts(_valid((0, 60)), 30)
    assert (count_l[60], count_r[60]) == (31, 1)
    assert (count_l[30], count_r[30]) == (31, 31)
    assert (count_l[0], count_r[0]) == (1, 31)
    assert (count_l[350], count_r[350]) == (0, 21)  # wraps around 0


def test_good_orientations_are_the_half_occluded_views() -> None:
    good = good_orientations(_valid((0, 60)), 30, 5.0)
    # alpha = 5: 6 valid on one side, 31 on the other (31 >= 5 * 6); alpha = 6: 7 vs 31 fails
    assert np.flatnonzero(good).tolist() == [0, 1, 2, 3, 4, 5, 55, 56, 57, 58, 59, 60]
    assert not good_orientations(np.zeros(360, bool), 30, 5.0).any()


def test_eq_5_9_picks_the_good_direction_nearest_the_heading() -> None:
    valid = _valid((0, 60))
    good = good_orientations(valid, 30, 5.0)
    assert choose_orientation(valid, good, 50.0) == (55, OrientationKind.GOOD)
    assert choose_orientation(valid, good, 200.0) == (60, OrientationKind.GOOD)
    assert choose_orientation(valid, good, 280.0) == (0, OrientationKind.GOOD)
    assert choose_orientation(valid, good, 355.0) == (0, OrientationKind.GOOD)  # wraps
    full = np.ones(360, dtype=bool)  # surrounded: no half is emptier than the other
    assert choose_orientation(full, good_orientations(full, 30, 5.0), 123.4) == (
        123, OrientationKind.VALID)
    none = np.zeros(360, dtype=bool)
    assert choose_orientation(none, none, -90.0) == (270, OrientationKind.KEEP)


def test_orientation_from_a_grid_sees_a_wall_with_one_half() -> None:
    geo = GridGeometry(60, 60, 0.1, (0.0, 0.0))
    obstacle = np.zeros(geo.shape, dtype=bool)
    obstacle[30:, 45] = True  # a wall to the north-east of the target, ending at its row
    valid = lines_of_sight_hit(obstacle, table_for(geo), geo, (30, 30))
    good = good_orientations(valid, 30, 5.0)
    deg, kind = choose_orientation(valid, good, 0.0)
    assert valid[:63].all() and not valid[90:300].any()  # the wall spans about 0-63 deg
    assert kind is OrientationKind.GOOD and deg == 0
    count_cw, count_ccw = window_counts(valid, 30)
    assert count_ccw[0] == 31 and count_cw[0] <= 2  # the left half sees the wall, the right not


def test_rotation_prefers_the_side_with_features() -> None:
    features = _valid((180, 359))  # nothing between 0 and 90 going anticlockwise
    assert rotation_direction(features, 0, 90) is Rotation.CLOCKWISE  # the long way, 270 deg
    assert rotation_direction(np.zeros(360, bool), 0, 90) is Rotation.ANTICLOCKWISE  # shorter
    assert rotation_direction(np.zeros(360, bool), 90, 0) is Rotation.CLOCKWISE
    assert rotation_direction(_valid((0, 90)), 0, 90) is Rotation.ANTICLOCKWISE
    # equal densities: the shorter way
    assert rotation_direction(np.ones(360, bool), 10, 350) is Rotation.CLOCKWISE
    assert rotation_direction(features, 45, 45) is Rotation.ANTICLOCKWISE  # no turn


def test_translation_direction_from_the_bearing() -> None:
    assert translation_direction(0, 0, 0.0, 1.0, 0.2, 45.0) is Direction.FORWARD
    assert translation_direction(0, 0, 0.0, -1.0, 0.3, 45.0) is Direction.BACKWARD
    assert translation_direction(0, 0, 0.0, 0.1, 1.0, 45.0) is Direction.SHIFT
    assert translation_direction(0, 0, np.pi / 2, 0.1, 1.0, 45.0) is Direction.FORWARD


def test_fallback_orientation_turns_towards_features() -> None:
    assert fallback_orientation(_valid((40, 50)), 0.0, 45.0, 40.0) == 45
    assert fallback_orientation(_valid((300, 320)), 0.0, 45.0, 40.0) == 315
    assert fallback_orientation(np.zeros(360, bool), 0.0, 45.0, 40.0) == 45
