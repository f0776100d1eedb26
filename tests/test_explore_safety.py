"""Issue 11's map-side safety: lines of sight only, two proof heights, unknown clearance,
frontier retirement, the look-around, and the blank-view cue."""

from __future__ import annotations

import math

import numpy as np

from monoexplore.explore.blank_view import BlankViewConfig, blank_fraction, block_std
from monoexplore.explore.config import GridConfig, RaycastConfig
from monoexplore.explore.decision import DecisionKind, decide_look, unlooked_heading
from monoexplore.explore.grid import DronePose
from monoexplore.explore.occupancy import OccupancyMap
from monoexplore.messages import Rotation

GRID = GridConfig(resolution_m=0.1, width_cells=60, height_cells=40, origin_xy_m=(0.0, 0.0))
CAM = DronePose(0.55, 2.05, 1.0, 0.0)  # cell (20, 5), camera 1 m up, looking +x


def _floor(x: float, y: float = 2.05) -> np.ndarray:
    return np.array([[x, y, 0.0]])


def test_only_the_points_this_frame_measured_end_rays() -> None:
    """A floor point mapped from elsewhere, hidden from here behind a plain (featureless,
    pointless) box, must not clear the box: rays end only at points seen in this frame."""
    occ = OccupancyMap(GRID, RaycastConfig())
    hidden, seen = _floor(4.05), _floor(3.05, 1.55)
    occ.set_points(np.zeros((0, 3)), np.vstack([hidden, seen]))
    occ.integrate_view(CAM, seen=seen)
    assert not occ.free[20, 10:40].any()  # the row to the hidden point stays unknown
    assert occ.free[15:20, 20:28].any()  # the ray to the seen point cleared its own cells
    occ.integrate_view(CAM)  # the older rule: every map point in the view wedge
    assert occ.free[20, 20:38].any()


def test_navigable_is_not_reported_free_until_proven_to_the_floor() -> None:
    """z_i = 1 - i/30 along the ray to the floor 3 m ahead: cells crossed at <= 0.94 m are
    navigable, only those crossed at <= 0.25 m are published free."""
    occ = OccupancyMap(GRID, RaycastConfig(end_margin_cells=0))
    end = _floor(3.55)  # cell (20, 35): 30 cells ahead
    occ.set_points(np.zeros((0, 3)), end)
    occ.integrate_view(CAM, seen=end)
    nav = np.nonzero(occ.free[20])[0]
    rep = np.nonzero(occ.floor_proven[20])[0]
    assert nav.min() == 5 + 2 and rep.min() == 5 + 23  # i >= 2 (z <= 0.94), i >= 23 (<= 0.25)
    data = occ.data()
    assert data[20, 5 + 10] == -1 and data[20, 5 + 25] == 0  # navigable only / proven free


def test_close_looks_are_counted_up_to_the_first_obstacle() -> None:
    occ = OccupancyMap(GRID, RaycastConfig())
    wall = np.array([[1.55, y, 1.0] for y in np.arange(1.0, 3.2, 0.05) for _ in range(4)])
    occ.set_points(wall)
    occ.count_looks(CAM, 2.5)
    assert occ.looks[20, 6:15].min() == 1 and occ.looks[20, 16:].max() == 0  # wall at col 15


def test_the_look_around_turns_to_the_nearest_unseen_heading() -> None:
    here = DronePose(1.0, 1.0, 1.0, 0.0)
    views = np.array([[1.0, 1.0, 0.0], [1.05, 1.0, math.radians(44.0)], [5.0, 5.0, math.pi]])
    assert unlooked_heading(views, here, 0.5, 45.0) == -45.0  # 0 and 45 seen; 180 far away
    d = decide_look(views, here)
    assert d.kind is DecisionKind.LOOK and (d.x, d.y) == (1.0, 1.0)  # no translation
    assert d.yaw_deg == -45 and d.rot is Rotation.CLOCKWISE
    every = np.array([[1.0, 1.0, math.radians(a)] for a in range(0, 360, 45)])
    assert decide_look(every, here).kind is DecisionKind.NONE


def test_blank_view_tells_a_plain_surface_from_texture() -> None:
    rng = np.random.default_rng(1)
    plain = np.clip(128 + rng.normal(0, 2.0, (360, 640)), 0, 255).astype(np.uint8)  # noise only
    texture = rng.integers(0, 255, (360, 640)).astype(np.uint8)
    assert blank_fraction(plain) == 1.0 and blank_fraction(texture) == 0.0
    floor_below = plain.copy()
    floor_below[300:] = texture[300:]  # a textured floor visible in the bottom rows
    assert blank_fraction(floor_below) < BlankViewConfig().blank_fraction_stop
    np.testing.assert_allclose(block_std(np.tile([[0, 2], [2, 0]], (16, 16)), 32), [[1.0]])


def test_a_blank_view_withdraws_free_space_the_map_claimed_ahead() -> None:
    occ = OccupancyMap(GRID, RaycastConfig())
    occ.free[20, 5:40] = occ.floor_proven[20, 5:40] = True  # 3.5 m free straight ahead
    assert abs(occ.free_run_m(CAM, 3.0) - 3.0) < 1e-9
    occ.withdraw_wedge(CAM, 0.4, 3.0, 15.0)
    assert occ.free[20, 5:9].all() and not occ.free[20, 10:35].any()  # 0.4 m .. 3 m gone
    assert occ.free[20, 36:40].all()  # beyond the checked range: untouched
    assert occ.free_run_m(CAM, 3.0) < 0.5


def test_the_exploration_node_flags_a_map_the_camera_contradicts() -> None:
    from monoexplore.bus import Bus
    from monoexplore.clock import SimClock
    from monoexplore.explore import Planner
    from monoexplore.explore.config import ExploreConfig
    from monoexplore.messages import Event, Header, PoseStamped
    from monoexplore.mission.nodes import BLANK_VIEW_CONFLICT, ExplorationNode
    from monoexplore.mission.topics import mission_registry

    bus = Bus(SimClock(), mission_registry())
    planner = Planner(ExploreConfig(grid=GRID))
    node = ExplorationNode(bus, planner, 200_000_000)
    seen: list[str] = []
    bus.subscribe("/events", lambda e: seen.append(e.name))
    bus.publish("/slam/view_origin", PoseStamped(Header(0, 0, "map"), (0.55, 2.05, 1.0),
                                                 (-0.5, 0.5, -0.5, 0.5)))  # looking along x
    blank = Event(Header(0, 0, "camera"), "blank_view", {"blank_fraction": 1.0})
    bus.publish("/perception/blank_view", blank)
    assert seen == []  # nothing claimed free ahead: the map and the camera agree
    planner.occupancy.free[20, 5:40] = True
    bus.publish("/perception/blank_view", blank)
    assert seen == [BLANK_VIEW_CONFLICT] and node.conflicts == 1
    assert not planner.occupancy.free[20, 12:30].any()


def test_the_altimeter_proves_the_floor_below() -> None:
    occ = OccupancyMap(GRID, RaycastConfig())
    occ.prove_floor(1.05, 2.05, 0.12)  # cell (20, 10)'s centre and its 4 neighbours (0.1 m)
    rows, cols = np.nonzero(occ.floor_proven)
    assert sorted(zip(rows.tolist(), cols.tolist(), strict=True)) == [
        (19, 10), (20, 9), (20, 10), (20, 11), (21, 10)]
    assert (occ.free == occ.floor_proven).all() and occ.data()[20, 10] == 0
    occ.prove_floor(-5.0, -5.0, 0.12)  # off the grid: nothing
    assert occ.floor_proven.sum() == 5


def test_disc_mask_in_windows_equals_the_whole_grid_rule() -> None:
    from monoexplore.explore.grid import GridGeometry
    from monoexplore.explore.visited import disc_mask

    geo = GridGeometry(60, 40, 0.1, (0.0, 0.0))
    xs, ys = geo.centres()
    rng = np.random.default_rng(0)
    for _ in range(100):  # centres inside and outside the grid, radii from a cell to 2 m
        centres = rng.uniform(-1.0, 7.0, (int(rng.integers(1, 4)), 2))
        radius = float(rng.uniform(0.01, 2.0))
        ref = np.zeros(geo.shape, dtype=bool)
        for cx, cy in centres:
            ref |= (xs - cx) ** 2 + (ys - cy) ** 2 <= radius**2
        np.testing.assert_array_equal(disc_mask(geo, centres, radius), ref)
