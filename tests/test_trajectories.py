"""Scripted trajectories are generated from any room's floor plan and are flyable."""

import math

import numpy as np
import pytest

from monoexplore.sim.trajectories import TrajectoryConfig, make_trajectory
from monoexplore.world import builtin_rooms, load_room
from monoexplore.world.geometry import distance_to_surfaces


@pytest.mark.parametrize("room_name", builtin_rooms())
def test_survey_keeps_clear_of_everything_and_turns_gently(room_name: str) -> None:
    room = load_room(room_name)
    tr = make_trajectory("survey", room, 60.0)
    cfg = TrajectoryConfig()
    assert tr.duration_s == pytest.approx(60.0)
    assert np.allclose(tr.xyz[0, :2], room.start.position) and tr.yaw[0] == room.start.yaw
    loop = tr.xyz[tr.t_s > 15.0]
    d = distance_to_surfaces(room, loop)
    assert d.min() >= cfg.min_clearance_m - 0.1, f"survey passes {d.min():.2f} m from a surface"
    assert cfg.z_low_m - 1e-6 <= loop[:, 2].min() and loop[:, 2].max() <= cfg.z_high_m + 1e-6
    yaw_rate = np.abs(np.diff(tr.yaw) / np.diff(tr.t_s))
    assert math.degrees(yaw_rate.max()) < 35.0
    speed = np.linalg.norm(np.diff(tr.xyz, axis=0), axis=1) / np.diff(tr.t_s)
    assert speed.max() <= cfg.speed_max_mps + 0.05
    assert tr.path_length_m() > 8.0  # it really goes round the room


@pytest.mark.parametrize(
    ("room_name", "median_m"), [("airlab", 1.4), ("bare", 1.4), ("office", 1.25)]
)
def test_survey_keeps_1_5_m_where_the_room_allows(room_name: str, median_m: float) -> None:
    """1.5 m from everything where a 10 m loop fits at that distance; less in a furnished
    office, where the loop shrinks its clearance rather than its length."""
    room = load_room(room_name)
    tr = make_trajectory("survey", room, 60.0)
    d = distance_to_surfaces(room, tr.xyz[tr.t_s > 15.0])
    assert np.median(d) >= median_m


def test_rotation_spins_in_place_after_a_short_baseline() -> None:
    room = load_room("airlab")
    tr = make_trajectory("rotation", room, 30.0)
    start = np.array(room.start.position)
    assert np.linalg.norm(tr.xyz[:, :2] - start, axis=1).max() == pytest.approx(0.6, abs=0.01)
    late = tr.t_s > 12.0
    assert np.allclose(tr.xyz[late, :2], start, atol=1e-6)
    assert tr.yaw[-1] - tr.yaw[0] > math.pi  # more than half a turn, yaw only


def test_init_climbs_and_descends_over_the_start() -> None:
    room = load_room("office")
    tr = make_trajectory("init", room, 14.0)
    assert np.allclose(tr.xyz[:, :2], room.start.position)
    assert tr.xyz[:, 2].max() == pytest.approx(1.8, abs=1e-6)
    assert tr(0.0)[2] == pytest.approx(1.0) and tr(14.0)[2] == pytest.approx(1.0)


def test_bad_names_and_durations() -> None:
    room = load_room("bare")
    with pytest.raises(ValueError):
        make_trajectory("loop-de-loop", room, 10.0)
    with pytest.raises(ValueError):
        make_trajectory("survey", room, 0.0)
