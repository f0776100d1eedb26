"""The thin node harnesses on a bus with fakes: stale input -> hover, blackout injection, the
exploration node's Strategy exchange, and the communication node's landing rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monoexplore.bus import Bus
from monoexplore.clock import SimClock
from monoexplore.control import PidController, Waypoint
from monoexplore.explore import Planner
from monoexplore.fusion.types import EstimatorMode, FilterState
from monoexplore.messages import (
    CmdVel,
    Direction,
    DroneState,
    Event,
    FlightState,
    Header,
    Image,
    Navdata,
    PointCloud,
    PoseStamped,
    Rotation,
    SlamReport,
    SlamState,
    Strategy,
    TrackingQuality,
)
from monoexplore.mission.config import FaultConfig, MissionConfig, MissionParams
from monoexplore.mission.nodes import (
    NOTHING_TO_EXPLORE,
    ControlNode,
    DroneNode,
    ExplorationNode,
)
from monoexplore.mission.state_machine import LandingReason, MissionEvent, MissionState
from monoexplore.mission.topics import mission_registry

MS = 1_000_000
# camera optical frame (z forward, x right, y down) looking along map x: R = [[0,0,1],[-1,0,0],
# [0,-1,0]] as a quaternion (x, y, z, w)
CAMERA_ALONG_X = (-0.5, 0.5, -0.5, 0.5)


def nav(t_ns: int, battery: float = 90.0, state=FlightState.HOVERING) -> Navdata:
    return Navdata(Header(0, t_ns, "base_link"), 0, 0, 0, 0, 0, 0, 1.0, battery, state)


def fstate(t_ns=0) -> FilterState:
    x = np.zeros(10)
    x[2] = 1.0
    return FilterState(t_ns, x, np.eye(10), EstimatorMode.VISUAL, TrackingQuality.GOOD, 1.0,
                       1.0, 0.01, 0.0, 1.0)


class FakeFusion:
    def __init__(self) -> None:
        self.altitude_checks = 0

    def predicted(self, now_ns):
        return fstate(now_ns)

    current = predicted

    def check_altitude(self, cfg) -> None:  # the thesis's check before each planning step
        self.altitude_checks += 1


def test_control_hovers_when_navdata_is_stale():
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    sent: list[CmdVel] = []
    bus.subscribe("/cmd_vel", sent.append)
    ctl = ControlNode(bus, FakeFusion(), PidController())
    ctl.hold(Waypoint(2.0, 0.0, 1.0, 0.0), 0)
    for k in range(20):  # navdata at 200 Hz: alive
        clock.set_ns(k * 5 * MS)
        bus.publish("/drone/navdata", nav(clock.now_ns()))
    ctl.tick(clock.now_ns())
    assert sent[-1].linear_x > 0.1  # PID flies towards x = 2
    clock.set_ns(clock.now_ns() + 300 * MS)  # 0.3 s without navdata (limit 0.1 s)
    ctl.tick(clock.now_ns())
    assert sent[-1] == CmdVel() and ctl.stale_hovers == 1


class FakeDrone:
    def __init__(self, clock):
        self.clock, self.sent, self.cmds = clock, [], []

    def spin(self, duration_ns):
        t0 = self.clock.now_ns()
        self.clock.set_ns(t0 + duration_ns)
        img = np.full((4, 4, 3), 128, np.uint8)
        return [Image(Header(0, t0 + duration_ns, "camera"), img)]

    def send(self, cmd):
        self.sent.append(cmd)

    def takeoff(self):
        self.cmds.append("takeoff")

    def land(self):
        self.cmds.append("land")


def test_drone_node_blacks_out_the_camera_for_the_configured_window():
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    images = bus.subscribe_inbox("/drone/image", maxlen=1000)
    drone = FakeDrone(clock)
    node = DroneNode(bus, drone, FaultConfig(blackout_start_s=1.0, blackout_duration_s=0.5))
    bus.publish("/events", Event(Header(0, 0, "map"), "drone_command", {"action": "takeoff"}))
    assert drone.cmds == ["takeoff"]
    for _ in range(20):
        node.step(100 * MS)
    dark = [m.header.stamp_ns / 1e9 for m in images.drain() if not m.data.any()]
    assert np.allclose(dark, [1.0, 1.1, 1.2, 1.3, 1.4])
    bus.publish("/cmd_vel", CmdVel(linear_x=0.3))
    assert drone.sent[-1].linear_x == 0.3


def pose_msg(x, y, t_ns) -> PoseStamped:
    return PoseStamped(Header(1, t_ns, "map"), (x, y, 1.0), (0.0, 0.0, 0.0, 1.0))


def request(state: DroneState, x=0.0, y=0.0) -> Strategy:
    return Strategy(Header(1, 0, "map"), state, x, y, 1.0, 0.0, 1.0, Direction.FORWARD, 0,
                    Rotation.CLOCKWISE)


def status(t_ns) -> SlamReport:
    return SlamReport(Header(1, t_ns, "slam"), SlamState.TRACKING, TrackingQuality.GOOD, 0, 100,
                      True)


def floor_cloud(half=2.8, n=29) -> np.ndarray:
    """Textured floor: points on a 0.2 m lattice at z = 0."""
    g = np.linspace(-half, half, n)
    xx, yy = np.meshgrid(g, g)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


def box_room_cloud(half=3.0, n=60) -> np.ndarray:
    s = np.linspace(-half, half, n)
    pts = []
    for z in (0.5, 1.0, 1.5):
        for v in s:
            pts += [(v, half, z), (v, -half, z), (half, v, z), (-half, v, z)]
    return np.array(pts, dtype=float)


def test_exploration_node_answers_hovering_with_an_action_and_marks_avoiding():
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    node = ExplorationNode(bus, Planner(MissionConfig().explore), 200 * MS)
    answers, events = [], []
    bus.subscribe("/planner/strategy", lambda s: answers.append(s)
                  if s.drone_state is DroneState.SENDING_ACTION else None)
    bus.subscribe("/events", events.append)
    bus.publish("/slam/points", PointCloud(Header(1, 0, "map"), box_room_cloud()))
    bus.publish("/planner/strategy", request(DroneState.DRONE_HOVERING))  # activates the node
    for k in range(8):
        clock.set_ns((k + 1) * 250 * MS)
        bus.publish("/slam/status", status(clock.now_ns()))
        bus.publish("/ekf/pose", pose_msg(0.0, 0.0, clock.now_ns()))
        # one frame's lines of sight: its camera (map frame, looking along x) and its points
        h = Header(k, clock.now_ns(), "map")
        bus.publish("/slam/view_origin", PoseStamped(h, (0.0, 0.0, 1.0), CAMERA_ALONG_X))
        bus.publish("/slam/view_points", PointCloud(h, np.vstack([box_room_cloud(),
                                                                  floor_cloud()])))
    bus.publish("/planner/strategy", request(DroneState.DRONE_HOVERING))
    assert answers, [e.name for e in events]
    a = answers[-1]
    assert np.hypot(a.x, a.y) > 0.2 and max(abs(a.x), abs(a.y)) <= 3.0 - 1.2 + 0.1
    bus.publish("/planner/strategy", request(DroneState.DRONE_AVOIDING, 1.0, 1.0))
    assert node.planner.visited.no_explore.any()


def test_exploration_node_reports_nothing_to_explore_without_a_map():
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    ExplorationNode(bus, Planner(MissionConfig().explore), 200 * MS)
    events = []
    bus.subscribe("/events", events.append)
    answers = []
    bus.subscribe("/planner/strategy", lambda s: answers.append(s.degree)
                  if s.drone_state is DroneState.SENDING_ACTION else None)
    bus.publish("/ekf/pose", pose_msg(0.0, 0.0, 0))
    for _ in range(3 * 7):  # nothing known: hover twice, then turn on the spot (issue 11);
        bus.publish("/planner/strategy", request(DroneState.DRONE_HOVERING))  # each once
    assert sorted(answers) == [-135, -90, -45, 45, 90, 135, 180]
    assert [e.name for e in events] == [NOTHING_TO_EXPLORE] * 14
    for _ in range(3):
        bus.publish("/planner/strategy", request(DroneState.DRONE_HOVERING))
    assert len(answers) == 7 and len(events) == 17  # ... then nothing is left


def comm_with(params: MissionParams):
    from monoexplore.mission.communication import CommunicationNode

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    fusion = FakeFusion()
    ctl = ControlNode(bus, fusion, PidController())
    comm = CommunicationNode(bus, fusion, ctl, MissionConfig(mission=params))
    landed = []
    bus.subscribe("/events", lambda e: landed.append(e.detail.get("action"))
                  if e.name == "drone_command" else None)
    return clock, bus, comm, landed


def test_battery_reserve_lands_with_outcome_battery():
    _clock, bus, comm, cmds = comm_with(MissionParams(battery_reserve_pct=20.0))
    bus.publish("/drone/navdata", nav(0))
    comm.tick(0)
    assert "takeoff" in cmds
    bus.publish("/drone/navdata", nav(10 * MS, battery=19.5))
    comm.tick(10 * MS)
    assert comm.sm.state is MissionState.LANDING and comm.sm.reason is LandingReason.BATTERY
    assert cmds[-1] == "land"


def test_stale_navdata_in_flight_lands():
    clock, bus, comm, _cmds = comm_with(MissionParams(navdata_land_after_s=2.0))
    bus.publish("/drone/navdata", nav(0))
    comm.tick(0)
    clock.set_ns(2_500 * MS)
    comm.tick(clock.now_ns())
    assert comm.sm.state is MissionState.LANDING and comm.sm.reason is LandingReason.LOST


def test_recovery_lands_when_navdata_odometry_says_it_wanders_blind():
    """The EKF can be pinned by wrong SLAM poses; the navdata ground speed cannot: more than
    max_blind_travel_m of it during a recovery lands the drone."""
    clock, bus, comm, _cmds = comm_with(MissionParams(max_blind_travel_m=1.0,
                                                     recovery_timeout_s=60.0))
    comm.executive.recovery.remember(0.0, 0.0, 1.0, 0.0)
    comm.sm.state = MissionState.HOVERING  # as after autoInit
    comm.executive._airborne_once = True
    ex = comm.executive
    ex._begin(comm.inputs(0))  # one step of the state machine, as a tick runs it
    ex._fire(MissionEvent.TRACKING_LOST, 0)
    comm._carry_out(ex._end(), 0)
    assert comm.sm.state is MissionState.PTAM_TRACKING_RECOVERING
    t = 0
    for _ in range(300):  # 1.5 s at 200 Hz, 1 m/s ground speed: 1.5 m of blind travel
        t += 5 * MS
        clock.set_ns(t)
        n = nav(t)
        bus.publish("/drone/navdata", Navdata(n.header, 0, 0, 0, 1.0, 0.0, 0, 1.0, 90.0,
                                              FlightState.FLYING))
        comm.tick(t)
        if comm.sm.state is not MissionState.PTAM_TRACKING_RECOVERING:
            break
    assert comm.sm.state in (MissionState.LANDING, MissionState.LANDED)
    assert comm.sm.reason is LandingReason.LOST
    assert 1.0 < comm.executive.odometry_m < 1.1


def test_control_climbs_when_the_altimeter_says_it_skims_a_surface():
    from monoexplore.messages import Altimeter

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    sent: list[CmdVel] = []
    bus.subscribe("/cmd_vel", sent.append)
    ctl = ControlNode(bus, FakeFusion(), PidController(), min_range_m=0.45)
    ctl.hold(Waypoint(0.0, 0.0, 1.0, 0.0), 0)
    bus.publish("/drone/navdata", nav(0, state=FlightState.FLYING))
    bus.publish("/drone/altimeter", Altimeter(Header(0, 0, "sonar"), 0.6))
    ctl.tick(0)
    assert sent[-1].linear_z < 0.3 and ctl.low_climbs == 0  # high enough: PID as is
    bus.publish("/drone/altimeter", Altimeter(Header(0, 1, "sonar"), 0.3))  # over a desk top
    ctl.tick(1)
    assert sent[-1].linear_z == 0.3 and ctl.low_climbs == 1
    bus.publish("/drone/navdata", nav(2, state=FlightState.LANDING))  # landing: no override
    ctl.tick(2)
    assert ctl.low_climbs == 1


def test_control_never_climbs_above_the_height_ceiling():
    """gen-3001 (fresh test grid, 22 Dec): the drone was pressed against a 2.9 m ceiling 42
    times while the PID kept climbing; above max_height_m (the altimeter's own height) it
    descends whatever the target and the estimate say."""
    from monoexplore.messages import Altimeter

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    sent: list[CmdVel] = []
    bus.subscribe("/cmd_vel", sent.append)
    ctl = ControlNode(bus, FakeFusion(), PidController(), max_height_m=2.1)
    ctl.hold(Waypoint(0.0, 0.0, 3.0, 0.0), 0)  # a target above the ceiling: PID climbs
    bus.publish("/drone/navdata", nav(0, state=FlightState.FLYING))
    bus.publish("/drone/altimeter", Altimeter(Header(0, 0, "sonar"), 2.0))
    ctl.tick(0)
    assert sent[-1].linear_z > 0.0 and ctl.high_descents == 0  # below the ceiling: as is
    bus.publish("/drone/altimeter", Altimeter(Header(0, 1, "sonar"), 2.2))
    ctl.tick(1)
    assert sent[-1].linear_z == -0.2 and ctl.high_descents == 1
    ctl.hold(Waypoint(0.0, 0.0, 0.5, 0.0), 2)  # a descent already: left alone
    ctl.tick(2)
    assert sent[-1].linear_z < -0.2 and ctl.high_descents == 1
    free = ControlNode(bus, FakeFusion(), PidController())  # no ceiling configured
    free.hold(Waypoint(0.0, 0.0, 3.0, 0.0), 3)
    bus.publish("/drone/navdata", nav(3, state=FlightState.FLYING))  # its liveness sees it
    assert free.tick(3).linear_z > 0.0 and free.high_descents == 0


class _LaggingSlam:
    """A SLAM stand-in whose mapper backlog the test scripts; records waits."""

    def __init__(self) -> None:
        self.backlog, self.waits = 0, 0

    @property
    def mapping_backlog(self) -> int:
        return self.backlog

    def wait_for_mapper(self, timeout_s: float = 30.0) -> None:
        self.waits += 1
        self.backlog = 0


def test_slam_node_waits_for_a_mapper_lagging_beyond_the_bound():
    from monoexplore.mission.nodes import SlamNode

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    slam = _LaggingSlam()
    node = SlamNode(bus, slam, 1000 * MS, max_mapping_lag_ns=500 * MS)  # type: ignore[arg-type]
    t = 0

    def frame(backlog: int) -> None:
        nonlocal t
        slam.backlog = backlog
        t += 33 * MS
        clock.set_ns(t)
        node._bound_mapping_lag()

    for _ in range(10):  # a backlog that clears within the bound: never waits
        frame(1)
        frame(1)
        frame(0)
    assert slam.waits == 0
    for _ in range(15):  # 15 frames = 495 ms of backlog: still within the bound
        frame(2)
    assert slam.waits == 0
    frame(2)
    frame(2)  # now beyond 500 ms since the backlog appeared
    assert slam.waits == 1 and node.mapper_waits == 1
    unbounded = SlamNode(Bus(clock, mission_registry()), slam, 1000 * MS)  # type: ignore[arg-type]
    slam.backlog = 5
    for _ in range(100):
        t += 33 * MS
        clock.set_ns(t)
        unbounded._bound_mapping_lag()
    assert slam.waits == 1  # no bound configured: never waits


def test_exploration_node_keeps_a_reset_maps_obstacles():
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    node = ExplorationNode(bus, Planner(MissionConfig().explore), 200 * MS)
    old = box_room_cloud()
    bus.publish("/slam/points", PointCloud(Header(1, 0, "map"), old))
    bus.publish("/planner/strategy", request(DroneState.DRONE_HOVERING))  # activates the node
    bus.publish("/events", Event(Header(0, 0, "map"), "slam_map_reset", {"map_id": 1}))
    updates = []
    node.planner.update = lambda cloud=None, pose=None: updates.append((cloud, pose))  # type: ignore[method-assign]
    new = np.array([[0.5, 0.5, 1.0], [0.6, 0.5, 1.0]])
    bus.publish("/slam/points", PointCloud(Header(2, 0, "map"), new))
    cloud = updates[-1][0]
    assert len(cloud) == len(old) + len(new)  # the old map's walls are still obstacles
    np.testing.assert_array_equal(cloud[-2:], new)
    bus.publish("/events", Event(Header(0, 0, "map"), "slam_map_reset", {"map_id": 2}))
    bus.publish("/slam/points", PointCloud(Header(3, 0, "map"), new[:1]))
    assert len(updates[-1][0]) == len(old) + len(new) + 1  # every lost map is kept


def test_fusion_node_drops_the_old_maps_cloud_on_a_reset():
    from monoexplore.mission.nodes import FusionNode

    class _Est:
        slam_to_map = None

    bus = Bus(SimClock(), mission_registry())
    node = FusionNode.__new__(FusionNode)
    node.bus, node.est, node._inputs = bus, _Est(), 0
    node._raw = PointCloud(Header(1, 0, "slam"), box_room_cloud())
    node._emit([Event(Header(0, 0, "map"), "slam_map_reset", {"map_id": 1})])
    assert node._raw is None  # never transformed with the new map's similarity


def test_the_fallback_landing_trusts_navdata_only() -> None:
    """When the loop fails the runner lands the drone directly; touchdown comes from the
    drone's own navdata flight state. The fake has no simulator truth to read at all."""
    from types import SimpleNamespace

    from monoexplore.messages import CmdVel, FlightState, Header, Navdata
    from monoexplore.mission.runner import _emergency_landing

    class NavdataOnlyDrone:
        def __init__(self) -> None:
            self.landing, self.spins, self.sent = False, 0, []

        def send(self, cmd: CmdVel) -> None:
            self.sent.append(cmd)

        def land(self) -> None:
            self.landing = True

        def spin(self, duration_ns: int) -> list:
            self.spins += 1
            state = FlightState.LANDED if self.spins >= 4 else FlightState.LANDING
            return [Navdata(Header(0, self.spins * duration_ns, "base_link"), 0, 0, 0, 0, 0,
                            0, 0.5, 80.0, state)]

    drone = NavdataOnlyDrone()
    comm = SimpleNamespace(sm=SimpleNamespace(reason=None),
                           executive=SimpleNamespace(touchdown_ns=None))
    mission = SimpleNamespace(drone=drone, comm=comm, now_ns=123)
    assert _emergency_landing(mission) == "emergency landing"
    assert drone.landing and drone.sent == [CmdVel()]
    assert drone.spins == 4  # stopped at the first LANDED navdata, not at the timeout
    assert comm.executive.touchdown_ns == 123 and comm.sm.reason is not None


class _WrongVzFusion:
    """The filter's vertical velocity badly wrong (-3 m/s) while the drone hovers: what
    gen-3001's filter read after a scale recovery while it climbed at +0.5 m/s."""

    def predicted(self, now_ns):
        s = fstate(now_ns)
        x = s.x.copy()
        x[5] = -3.0
        return FilterState(now_ns, x, s.P, s.mode, s.tracking, s.scale, s.scale_accuracy,
                           s.scale_std, s.ground_elevation_m, s.altimeter_range_m)

    current = predicted


def test_the_climb_derivative_uses_the_measured_vertical_speed():
    """Holding the height it is at: on the filter's vz the derivative alone commands a full
    climb (0.1 x 3 m/s, then x rise factor 2.5); on the navdata's measured vz (0) nothing."""
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    on_filter = ControlNode(bus, _WrongVzFusion(), PidController())
    on_navdata = ControlNode(bus, _WrongVzFusion(), PidController(), vz_from_navdata=True)
    bus.publish("/drone/navdata", nav(0, state=FlightState.FLYING))  # vz 0
    for ctl in (on_filter, on_navdata):
        ctl.hold(Waypoint(0.0, 0.0, 1.0, 0.0), 0)  # where the estimate is
    assert on_filter.tick(0).linear_z == pytest.approx(0.75)
    assert on_navdata.tick(0).linear_z == pytest.approx(0.0, abs=1e-12)
    nan_vz = Navdata(Header(0, 1, "base_link"), 0, 0, 0, 0, 0, float("nan"), 1.0, 90.0,
                     FlightState.FLYING)
    bus.publish("/drone/navdata", nan_vz)  # no measured vz: the filter's, as before
    assert on_navdata.tick(1).linear_z == pytest.approx(0.75)


def test_faster_than_the_brake_speed_the_firmware_hover_brakes_until_released():
    """Issue 14: a gust pushed airlab to 0.92 m/s (normal flights stay under 0.55 m/s). Above
    brake_speed_mps the control node sends the AR.Drone's hover (its firmware brakes on the
    optical flow), one event per brake, until the speed is under brake_release_mps; then the
    PID's command again. Not on the ground, not without the setting."""
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    events: list[Event] = []
    bus.subscribe("/events", events.append)
    ctl = ControlNode(bus, FakeFusion(), PidController(), brake_speed_mps=0.7,
                      brake_release_mps=0.25)
    off = ControlNode(bus, FakeFusion(), PidController())
    for c in (ctl, off):
        c.hold(Waypoint(2.0, 0.0, 1.0, 0.0), 0)  # 2 m ahead: the PID pitches forward

    def at(k: int, vx: float, state=FlightState.FLYING) -> CmdVel:
        bus.publish("/drone/navdata", Navdata(Header(0, k, "base_link"), 0, 0, 0, vx, 0.0, 0.0,
                                              1.0, 90.0, state))
        return ctl.tick(k)

    assert at(1, 0.5).linear_x > 0.0 and not ctl.braking  # normal speed: the PID flies
    assert at(2, 0.9) == CmdVel() and ctl.brakes == 1  # pushed: hover
    assert at(3, 0.4) == CmdVel()  # still braking above the release speed
    assert at(4, 0.2).linear_x > 0.0 and not ctl.braking  # released: the task again
    assert [e.detail for e in events if e.name == "speed_brake"] == [{"speed_mps": 0.9}]
    assert off.tick(5).linear_x > 0.0  # no brake configured: as before
    at(6, 0.9, FlightState.LANDING)  # not while landing (the firmware lands on its own)
    assert not ctl.braking and ctl.brakes == 1


def test_while_braking_the_pid_integral_holds():
    """Review (issue 14): while the firmware brakes the PID's error toward the target grows
    for a second or two; winding its integral up then would push the drone harder once the
    brake releases. The integral (the height's: ki_rp is 0 by the thesis's gains) holds
    through the brake and integrates again after it."""
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    ctl = ControlNode(bus, FakeFusion(), PidController(), brake_speed_mps=0.7,
                      brake_release_mps=0.25)
    ctl.hold(Waypoint(2.0, 0.0, 2.0, 0.0), 0)  # 1 m above

    def at(s: float, vx: float) -> None:
        clock.set_ns(int(s * 1e9))
        bus.publish("/drone/navdata", Navdata(Header(0, int(s * 1e9), "base_link"), 0, 0, 0, vx,
                                              0.0, 0.0, 1.0, 90.0, FlightState.FLYING))
        ctl.tick(int(s * 1e9))

    at(0.0, 0.3)
    at(0.05, 0.3)  # flying: the height integral grows
    before = ctl.pid._i[2]
    assert before > 0.0
    for s in (0.1, 0.15, 0.2):  # pushed to 0.9 m/s: braking
        at(s, 0.9)
    assert ctl.braking and ctl.pid._i[2] == before
    at(0.25, 0.1)  # released
    assert not ctl.braking and ctl.pid._i[2] > before


def test_a_hardware_links_events_go_on_the_events_topic():
    """Issue 15: what a backend's link reports (lost, landing on it, back) is published on
    /events as ``drone_link`` (so the station shows it and the recording keeps it), each
    once; a drone without a link (the simulator) publishes none."""
    from monoexplore.mission.nodes import DRONE_LINK, DroneNode

    class _LinkDrone:
        clock = SimClock()

        def __init__(self):
            self.pending = [(1_000_000_000, "link_lost"), (4_000_000_000, "link_lost_landing")]

        def send(self, cmd):
            pass

        def spin(self, duration_ns):
            self.clock.advance_ns(duration_ns)
            return []

        def link_events(self):
            out, self.pending = self.pending, []
            return out

    d = _LinkDrone()
    bus = Bus(d.clock, mission_registry())
    events: list[Event] = []
    bus.subscribe("/events", events.append)
    node = DroneNode(bus, d)
    node.step(10_000_000)
    node.step(10_000_000)
    got = [(e.name, e.detail) for e in events if e.name == DRONE_LINK]
    assert got == [(DRONE_LINK, {"what": "link_lost", "at_s": 1.0}),
                   (DRONE_LINK, {"what": "link_lost_landing", "at_s": 4.0})]


def test_a_camera_stream_that_stops_is_a_loss_that_no_stale_count_ends():
    """Issue 12 (found by bench control on the mission loop): the GOOD frames counted before
    the camera stopped ended the recovery at once -- lost, "regained", lost again at every
    tick while no frame came. Now the loss holds until frames come back and
    ``regained_frames`` of them track."""
    params = MissionParams(recovery_timeout_s=60.0)
    clock, bus, comm, _ = comm_with(params)
    comm.executive.recovery.remember(0.0, 0.0, 1.0, 0.0)
    comm.sm.state = MissionState.HOVERING  # as after autoInit
    comm.executive._airborne_once = True
    frame = np.zeros((4, 4), np.uint8)
    states, t = [], 0

    def tick(with_frame: bool) -> None:
        nonlocal t
        t += 20 * MS
        clock.set_ns(t)
        bus.publish("/drone/navdata", nav(t))
        if with_frame and (t // (20 * MS)) % 2 == 0:  # 25 Hz, on the camera's rate
            bus.publish("/drone/image", Image(Header(0, t, "camera"), frame))
            bus.publish("/slam/status", status(t))
        states.append(comm.tick(t))

    for _ in range(100):  # 2 s tracking well (the stream's first ticks, before its rate is
        tick(True)  # measured, are a loss of their own, recovered)
    assert comm.sm.state is MissionState.HOVERING and comm.executive._good > 10
    losses, recoveries = comm.executive.tracking_losses, comm.executive.recoveries
    for _ in range(100):  # 2 s without a frame
        tick(False)
    blind = states[100:]
    assert comm.executive.tracking_losses == losses + 1 and comm.executive.recoveries == recoveries
    first = blind.index(MissionState.PTAM_TRACKING_RECOVERING)
    assert set(blind[first:]) == {MissionState.PTAM_TRACKING_RECOVERING}  # no churn
    for _ in range(40):  # frames again: 10 GOOD in a row end the recovery
        tick(True)
    assert comm.sm.state is MissionState.HOVERING and comm.executive.recoveries == recoveries + 1
    assert comm.executive.tracking_losses == losses + 1


def _nav_v(t_ns: int, vx: float, vy: float = 0.0, vz: float = 0.0) -> Navdata:
    return Navdata(Header(0, t_ns, "base_link"), 0, 0, 0, vx, vy, vz, 1.0, 90.0,
                   FlightState.FLYING)


def test_the_navdata_spike_guard_replaces_spikes_and_believes_a_step_that_holds():
    """Issue 14 (12 slow wall contacts under navdata_spikes, gen-1002 on 57c1e7e): a
    velocity jump of more than 1 m/s between two packets is a spike -- the last accepted
    velocity stands in -- unless it holds for ``hold`` packets (a real change)."""
    from monoexplore.mission.nodes import NavdataSpikeGuard

    g = NavdataSpikeGuard(1.0, 5)
    seq = [0.3, 0.31, 2.31, 0.32, 0.33, 2.33, 2.33, 0.34]  # two spikes, one two packets long
    out = [g(_nav_v(i, v)).vx_mps for i, v in enumerate(seq)]
    assert out == [0.3, 0.31, 0.31, 0.32, 0.33, 0.33, 0.33, 0.34] and g.rejected == 3
    step = [g(_nav_v(10 + i, 1.8)).vx_mps for i in range(6)]  # a bump: 0.34 -> 1.8 stays
    assert step == [0.34, 0.34, 0.34, 0.34, 1.8, 1.8]
    assert g(_nav_v(20, 1.8, vz=1.5)).vz_mps == 0.0  # vz is guarded the same way
    m = g(_nav_v(21, 1.8, vy=2.5))
    assert (m.vx_mps, m.vy_mps) == (1.8, 0.0) and m.altitude_m == 1.0  # the rest as it came
    nan = g(_nav_v(22, float("nan")))
    assert math.isnan(nan.vx_mps)  # passes: the filter refuses it by name
    off = NavdataSpikeGuard(0.0, 5)
    assert off(_nav_v(0, 0.0)).vx_mps == 0.0 and off(_nav_v(1, 5.0)).vx_mps == 5.0


def test_the_drone_node_publishes_guarded_navdata_and_says_how_much_it_corrected():
    from monoexplore.mission.nodes import NavdataSpikeGuard

    class _Drone:
        def __init__(self) -> None:
            self.t = 0

        def spin(self, duration_ns):
            for _ in range(4):
                self.t += 5 * MS
                yield _nav_v(self.t, 2.5 if self.t == 10 * MS else 0.2)

        def send(self, cmd) -> None:
            pass

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    node = DroneNode(bus, _Drone(), spike_guard=NavdataSpikeGuard(1.0, 5))
    seen, told = [], []
    bus.subscribe("/drone/navdata", lambda n: seen.append(n.vx_mps))
    bus.subscribe("/events", lambda e: told.append(e.detail) if e.name == "navdata_corrected"
                  else None)
    clock.set_ns(20 * MS)
    node.step(20 * MS)
    assert seen == [0.2, 0.2, 0.2, 0.2] and told == [{"corrected": 1, "total": 1}]


def test_a_drone_command_travels_as_an_event_and_comes_back_typed():
    """Issue 12: the communication node's take-off / land / motor-cut requests are typed at
    both ends; on the wire the ``drone_command`` Event recordings have always carried."""
    from monoexplore.errors import MonoexploreError
    from monoexplore.mission.commands import DRONE_COMMAND, DroneAction, DroneCommand

    h = Header(0, 7, "map")
    for action in DroneAction:
        e = DroneCommand(action).to_event(h)
        assert (e.name, e.detail, e.header) == (DRONE_COMMAND, {"action": action.value}, h)
        assert DroneCommand.from_event(e) == DroneCommand(action)
    with pytest.raises(MonoexploreError, match="malformed drone_command"):
        DroneCommand.from_event(Event(h, DRONE_COMMAND, {"action": "flip"}))
