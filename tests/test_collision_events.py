"""report.json's ``collision_events``: a simulated drone (MuJoCo room, no renderer) flown into a
wall, an obstacle and the floor; each contact attributed to its room element, placed in the map
frame, stamped with flight time and the mission state; the map marks them."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from monoexplore.eval.report import Collision, Surface
from monoexplore.messages import CmdVel, FlightState, Header, OccupancyGrid
from monoexplore.mission.evaluation import (
    RunRecord,
    TruthLog,
    collision_events,
    evaluate_run,
)
from monoexplore.sim.drone import SimConfig, SimDrone
from monoexplore.sim.scene import RoomScene
from monoexplore.sim.truth import ContactSurfaces, attribute_contact, geom_surface
from monoexplore.world import room_from_dict

S = 1_000_000_000
HULL_R = 0.26


def room(yaw: float = 0.0) -> object:
    """4 x 3 m; edge 1 is the east wall x = 4, edge 2 the north wall y = 3; obstacle 0 a low
    mat in a corner, obstacle 1 a pillar at (2.5, 1.0)."""
    return room_from_dict({
        "version": 1, "name": "hits", "outline": [[0, 0], [4, 0], [4, 3], [0, 3]],
        "wall_texture": "poster",
        "obstacles": [{"type": "box", "center": [0.5, 2.5], "size": [0.4, 0.4], "height": 0.1},
                      {"type": "cylinder", "center": [2.5, 1.0], "radius": 0.3, "height": 2.7}],
        "start": {"position": [1.0, 2.0], "yaw": yaw},
    })  # fmt: skip


class Flight:
    """A SimDrone in the room with a TruthLog sampled every 50 ms, as ``fly()`` does."""

    def __init__(self, r, start_xy, yaw) -> None:
        self.room = r
        scene = RoomScene(r, texels_per_m=1.0)
        self.drone = SimDrone(scene, None, start_xy, yaw, SimConfig(seed=0))
        self.truth = TruthLog(self.drone.truth)
        self.takeoff_ns = self.drone.clock.now_ns()
        self.drone.takeoff()
        self.spin(6 * S, "taking_off")
        assert self.drone.truth.flight_state is FlightState.HOVERING

    def spin(self, duration_ns: int, state: str, until_hit: bool = False) -> None:
        end = self.drone.clock.now_ns() + duration_ns
        while self.drone.clock.now_ns() < end:
            self.drone.spin(S // 20)
            self.truth.sample(self.drone.clock.now_ns(), None, state)
            if until_hit and self.drone.truth.collisions:
                return

    def forward_until_hit(self, speed: float = 0.12) -> None:
        self.drone.send(CmdVel(linear_x=speed))
        self.spin(10 * S, "moving", until_hit=True)
        self.drone.send(CmdVel(linear_x=-speed))  # back off (hovering, it would drift back)
        self.spin(S, "avoiding")
        self.drone.send(CmdVel())

    def events(self) -> tuple[Collision, ...]:
        return collision_events(self.room, self.truth, self.takeoff_ns)


def test_wall_contact_is_attributed_to_its_edge_in_the_map_frame():
    f = Flight(room(math.pi / 2), (1.0, 2.0), math.pi / 2)  # facing north: the y = 3 wall
    f.forward_until_hit()
    (e,) = f.events()
    assert e.surface == Surface("wall", edge=2)
    # map frame: x = forward (world +y) from the take-off, y = left (world -x)
    wx, wy, wz = f.drone.truth.collision_records[0].position
    assert wy == pytest.approx(3.0 - HULL_R, abs=1e-3)  # the hull just touches the wall
    assert e.position == pytest.approx((wy - 2.0, -(wx - 1.0), wz), abs=1e-9)
    assert abs(e.position[1]) < 0.3 and e.position[2] == pytest.approx(1.0, abs=0.1)
    assert e.mission_state == "moving" and not e.crash and e.impact_speed_mps > 0
    hit_ns = f.drone.truth.collision_events[0].stamp_ns
    assert e.t_s == pytest.approx((hit_ns - f.takeoff_ns) * 1e-9)
    assert 6.0 < e.t_s < 16.0


def test_obstacle_and_floor_contacts_name_the_obstacle_and_the_floor():
    f = Flight(room(), (1.0, 1.0), 0.0)  # facing east, the pillar 1.5 m ahead
    f.forward_until_hit()
    f.drone.emergency()  # motors off: falls onto the floor, an impact (not a crash)
    f.spin(2 * S, "landing")
    hit, fall = f.events()
    assert hit.surface == Surface("obstacle", index=1)
    assert hit.position[0] == pytest.approx(2.5 - 0.3 - HULL_R - 1.0, abs=0.02)
    assert fall.surface == Surface("floor")
    assert fall.mission_state == "landing" and fall.position[2] == pytest.approx(0.06, abs=0.01)
    assert fall.t_s > hit.t_s


def test_no_contact_no_events_and_no_scene_built(monkeypatch):
    f = Flight(room(), (1.0, 2.0), 0.0)
    monkeypatch.setattr("monoexplore.sim.truth.ContactSurfaces", None)  # would fail if used
    assert f.events() == ()


def test_a_corner_or_an_unknown_solid_is_not_guessed():
    surfaces = ContactSurfaces(room())
    corner = surfaces.touching((4.0 - HULL_R, 3.0 - HULL_R, 1.0), 0.0)
    assert set(corner) == {"col_wall_1", "col_wall_2"}
    assert attribute_contact(corner, "wall") == {
        "kind": "unknown", "geom": "wall", "candidates": ["col_wall_1", "col_wall_2"]}
    assert attribute_contact(corner, "obstacle") == {"kind": "unknown", "geom": "obstacle"}
    assert attribute_contact(surfaces.touching((2.0, 1.5, 0.06), 0.0), "floor") == {
        "kind": "floor"}
    assert surfaces.touching((2.0, 2.0, 1.0), 0.0) == []
    assert geom_surface("col_ceiling") == {"kind": "ceiling"}
    assert geom_surface("col_wall_x") is None and geom_surface("hull") is None


def test_the_report_lists_the_events_and_the_map_marks_them(tmp_path):
    f = Flight(room(math.pi / 2), (1.0, 2.0), math.pi / 2)
    f.forward_until_hit()
    grid = OccupancyGrid(Header(0, 0, "map"), 0.1, 40, 40, (-2.0, -2.0),
                         np.full(1600, -1, dtype=np.int8))
    from monoexplore.eval import Outcome

    rec = RunRecord(
        room_name="hits", seed=0, strategy="dynamic", outcome=Outcome.TIME_LIMIT,
        flight_time_s=f.drone.truth.flight_time_s, wall_time_s=1.0, grids=[(6.0, grid)],
        final_grid=grid,
        visited_mask=np.zeros((40, 40), bool), targets_xy=np.zeros((0, 2)), est_scale=None,
        slam_cams=[], tracking_losses=0, recoveries=0, slam_track_ms=[], planner_ms=[],
        keyframes=0, map_points=0, takeoff_ns=f.takeoff_ns, unscaled_flight_s=2.5,
        peak_rss_mb=300.0)  # fmt: skip
    report = evaluate_run(f.room, f.truth, rec, tmp_path)
    assert report.collisions == 1 and report.collision_events[0].surface.edge == 2
    assert report.stop_reason == "time_limit"  # the mission gave none: the outcome's value
    assert report.unscaled_flight_s == 2.5 and report.peak_rss_mb == 300.0
    d = report.to_dict()
    assert d["collision_events"][0]["surface"] == {"kind": "wall", "edge": 2}
    assert cv2.imread(str(tmp_path / "map.png")) is not None
