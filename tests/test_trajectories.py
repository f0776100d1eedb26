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


# --- the survey keeps textured surface in view ----------------------------------------------

V = math.radians(TrajectoryConfig().view_vfov_deg) / 2


def _box_room(floor: str = "plain") -> object:
    from monoexplore.world.loader import room_from_dict

    return room_from_dict({
        "version": 1, "name": "box", "ceiling": 2.7,
        "outline": [[0, 0], [8, 0], [8, 4], [0, 4]], "wall_texture": "plain",
        "walls": [{"edge": 2, "texture": "poster"}], "floor_texture": floor,
        "ceiling_texture": "plain", "start": {"position": [4, 2], "yaw": 0.0},
    })


def test_textured_panorama_columns_match_the_view_geometry() -> None:
    """Camera 2 m from the poster (north) wall fills every column with it; the plain east
    wall 4 m away shows only the floor below atan(z / 4), textured or not."""
    from monoexplore.sim.trajectories import textured_panorama

    z = np.array([1.25])
    plain = textured_panorama(_box_room(), np.array([[4.0, 2.0]]), z, 2 * V, n_dirs=4)[0]
    carpet = textured_panorama(_box_room("carpet"), np.array([[4.0, 2.0]]), z, 2 * V,
                               n_dirs=4)[0]
    assert plain[1] == pytest.approx(1.0)  # north: poster from floor to above the view
    assert plain[0] == 0.0 and plain[3] == 0.0  # east / south: plain wall, plain floor
    floor_east = (V - math.atan(1.25 / 4.0)) / (2 * V)
    assert carpet[0] == pytest.approx(floor_east, abs=1e-9)
    assert carpet[3] == pytest.approx(0.0)  # the south wall is 2 m away: no floor in view


def test_yaw_path_turns_away_from_a_plain_stretch_and_only_there() -> None:
    from monoexplore.sim.trajectories import textured_yaw_path

    k, n = 8, 40  # 8 yaw states; outward = state 0 everywhere
    dev = np.tile(np.array([((s + 4) % 8 - 4) * math.pi / 4 for s in range(k)]), (n, 1))
    frac = np.ones((n, k))
    frac[10:20, 0] = frac[10:20, 7] = 0.0  # outward and one neighbour plain for a stretch
    path = textured_yaw_path(frac, dev, 0.5, math.pi, max_step=1)
    # the smallest turn (one state, the side that is textured), only over the stretch
    assert path.tolist() == [0] * 10 + [1] * 10 + [0] * 20
    no_plain = textured_yaw_path(np.ones((n, k)), dev, 0.5, math.pi)
    assert (no_plain == 0).all()


@pytest.mark.parametrize(("room_name", "changed"),
                         [("office", True), ("airlab", False), ("corridor", False)])
def test_survey_view_shows_texture_all_round(room_name: str, changed: bool) -> None:
    """Office: the outward view would stare at the plain west wall; the survey turns so at
    least ~half the image is textured. Airlab and corridor already are: their yaw is the
    outward one, unchanged."""
    from monoexplore.sim.trajectories import (
        _outward_yaw,
        survey_loop,
        textured_panorama,
        textured_view_yaw,
        view_fraction,
    )

    cfg = TrajectoryConfig()
    room = load_room(room_name)
    tr = make_trajectory("survey", room, 60.0)
    on_loop = tr.t_s > 15.0
    xyz, yaw = tr.xyz[on_loop][::10], tr.yaw[on_loop][::10]
    pano = textured_panorama(room, xyz[:, :2], xyz[:, 2], 2 * V)
    frac = view_fraction(pano, yaw, math.radians(cfg.view_hfov_deg))
    assert frac.min() >= cfg.min_textured_view - 0.05
    loop = survey_loop(room, cfg)
    spacing = np.linalg.norm(np.diff(loop, axis=0), axis=1).mean()
    outward = _outward_yaw(loop, cfg.yaw_smoothing_m / spacing)
    assert (not np.array_equal(textured_view_yaw(room, loop, outward, cfg), outward)) is changed
