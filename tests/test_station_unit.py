"""The station's pieces without a browser: latest-wins hub, token, command rules (every
state), the communication node waiting for the operator, refused commands logged, payload
maths, the static server -- and a slow client that reads nothing (timing + memory bound)."""

from __future__ import annotations

import json
import os
import threading
import time

import numpy as np
import pytest

from monoexplore.bench.station_clients import churning_viewers as _churning_viewers
from monoexplore.bench.station_clients import stalled_client as _stalled_client
from monoexplore.bus import Bus
from monoexplore.clock import SimClock
from monoexplore.control import PidController
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.messages import (
    DroneState,
    Event,
    FlightState,
    GridCells,
    Header,
    Image,
    OccupancyGrid,
    PointCloud,
    SlamReport,
    SlamState,
    TrackingQuality,
)
from monoexplore.mission.commands import (
    GROUND_COMMAND,
    CommandRequest,
    CommandResult,
    CommandSource,
    OperatorCommand,
    OperatorPhase,
    command_verdict,
    operator_phase,
)
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.nodes import ControlNode
from monoexplore.mission.state_machine import LandingReason, MissionState
from monoexplore.mission.topics import mission_registry
from monoexplore.station import payloads as pl
from monoexplore.station.app import StationApp
from monoexplore.station.config import StationConfig
from monoexplore.station.hub import Hub, new_token, token_ok
from monoexplore.station.server import NO_TOKEN, StationServer
from monoexplore.station.tap import StationTap
from test_mission_nodes import FakeFusion, nav

MS = 1_000_000
_C, _S = OperatorCommand, MissionState


def test_hub_is_latest_wins_per_client_cursor():
    hub = Hub()
    a, b = {}, {}
    for i in range(100):
        hub.put("camera", f"frame{i}")
    hub.put("map", "m0")
    assert hub.since(a) == [("camera", "frame99"), ("map", "m0")]  # 99 frames skipped
    assert hub.since(a) == []
    hub.put("camera", "frame100")
    assert hub.since(a) == [("camera", "frame100")]
    assert [k for k, _ in hub.since(b)] == ["map", "camera"]  # b never read: still 2 items
    assert hub.nbytes() == len("frame100") + len("m0")


def test_token_is_random_and_compared_strictly():
    t = new_token()
    assert len(t) >= 20 and t != new_token()
    assert token_ok(t, t) and not token_ok(t[:-1] + "x", t)
    assert not token_ok("", t) and not token_ok(None, t) and not token_ok(123, t)


def test_command_table():
    assert command_verdict(_C.TAKEOFF, _S.INITIALISING, False, False) is None
    assert command_verdict(_C.TAKEOFF, _S.HOVERING, True, False) == "already taken off"
    assert command_verdict(_C.START, _S.INITIALISING, False, False) == "take off first"
    assert command_verdict(_C.START, _S.HOVERING, True, False) is None
    assert command_verdict(_C.START, _S.HOVERING, True, True) == "already exploring"
    assert command_verdict(_C.LAND, _S.LANDED, True, True) is not None
    for s in MissionState:
        assert command_verdict(_C.EMERGENCY, s, True, True) is None
    assert operator_phase(_S.INITIALISING, False, False) is OperatorPhase.ON_GROUND
    assert operator_phase(_S.HOVERING, True, False) is OperatorPhase.READY
    assert operator_phase(_S.HOVERING, True, True) is OperatorPhase.EXPLORING


def test_command_messages_round_trip():
    req = CommandRequest(_C.LAND, CommandSource.STATION, False, "1.2.3.4:5", NO_TOKEN)
    assert CommandRequest.from_event(req.to_event(Header(3, 7, "map"))) == req
    res = CommandResult(_C.START, True, "", _S.HOVERING, OperatorPhase.EXPLORING, 3)
    assert CommandResult.from_event(res.to_event(Header(3, 7, "map"))) == res


def make_comm(auto_start: bool):
    from monoexplore.mission.communication import CommunicationNode

    bus = Bus(SimClock(), mission_registry())
    fusion = FakeFusion()
    comm = CommunicationNode(bus, fusion, ControlNode(bus, fusion, PidController()),
                             MissionConfig(), auto_start=auto_start)
    drone_cmds, results = [], []
    bus.subscribe("/events", lambda e: drone_cmds.append(e.detail["action"])
                  if e.name == "drone_command" else None)
    bus.subscribe(GROUND_COMMAND, lambda e: results.append(e.detail)
                  if e.name == "command_result" else None)
    return bus, comm, drone_cmds, results


def test_station_mode_waits_on_the_ground_for_takeoff_then_for_start():
    bus, comm, drone_cmds, results = make_comm(auto_start=False)
    bus.publish("/drone/navdata", nav(0))
    for _ in range(50):
        comm.tick(0)
    assert drone_cmds == [] and comm.phase is OperatorPhase.ON_GROUND
    comm.request(_C.START, CommandSource.STATION)
    assert results[-1]["accepted"] is False and results[-1]["reason"] == "take off first"
    comm.request(_C.TAKEOFF, CommandSource.STATION)
    comm.tick(0)
    assert drone_cmds == ["takeoff"] and results[-1]["accepted"] is True
    comm.sm.state = _S.HOVERING  # as after autoInit: without START it never asks the planner
    strategies = []
    bus.subscribe("/planner/strategy", lambda s: strategies.append(s)
                  if s.drone_state is DroneState.DRONE_HOVERING else None)
    comm.executive._good = MissionConfig().mission.regained_frames  # a good map (see the next test)
    bus.publish("/slam/points", PointCloud(Header(0, 0, "map"), np.ones((5, 3))))
    bus.publish("/drone/image", _tiny_frame(0))  # camera alive: no tracking loss
    comm.tick(0)
    assert strategies == [] and comm.phase is OperatorPhase.READY
    comm.request(_C.START, CommandSource.STATION)
    assert comm.fusion.altitude_checks == 0
    comm.tick(0)
    assert comm.phase is OperatorPhase.EXPLORING and len(strategies) == 1
    assert comm.fusion.altitude_checks == 1  # thesis §5.3: checked before the planning step


def _status(t_ns: int, good: bool) -> SlamReport:
    return SlamReport(Header(0, t_ns, "slam"), SlamState.TRACKING,
                      TrackingQuality.GOOD if good else TrackingQuality.POOR, 1, 50, True)


@pytest.mark.parametrize(("detail", "reason", "stop"), [
    ({}, LandingReason.COMPLETE, "no_reachable_frontier"),
    ({"proven_free_m2": 12.5}, LandingReason.COMPLETE, "no_reachable_frontier"),
    # issue 11: nothing to fly to on a map that proved ~no floor is not a finished room
    ({"proven_free_m2": 1.5}, LandingReason.LOST, "nothing_proven_free"),
])
def test_takeoff_resets_the_slam_and_start_waits_for_a_good_map(detail, reason, stop):
    """Issue 7 gap: a Start given while tracking is poor, or before any metric map, must not
    end in three 'nothing to explore' answers from the planner's still empty grid. The SLAM
    is reset at take-off (whatever it saw on the floor is dropped); the first request waits
    for regained_frames good frames and a cloud; its empty answer does not count. The
    landing is ``complete`` only on a map with at least ``min_proven_free_m2`` proven."""
    bus, comm, _cmds, _results = make_comm(auto_start=False)
    events, asked = [], []
    bus.subscribe("/events", lambda e: events.append(e.name))

    def planner(s):  # the exploration node with nothing to offer
        if s.drone_state is DroneState.DRONE_HOVERING:
            asked.append(bus.clock.now_ns())
            bus.publish("/events", Event(Header(0, bus.clock.now_ns(), "map"),
                                         "nothing_to_explore",
                                         {"request_seq": s.header.seq, **detail}))
    bus.subscribe("/planner/strategy", planner)
    m = MissionConfig().mission

    def run(t0_ms: int, t1_ms: int, good: bool) -> None:
        for t in range(t0_ms * MS, t1_ms * MS, 20 * MS):
            bus.clock.set_ns(t)
            bus.publish("/drone/navdata", nav(t))
            bus.publish("/drone/image", Image(Header(0, t, "camera"), np.zeros((2, 2, 3))))
            bus.publish("/slam/status", _status(t, good))
            comm.tick(t)

    bus.publish("/drone/navdata", nav(0))
    comm.request(_C.TAKEOFF, CommandSource.STATION)
    comm.tick(0)
    assert events[:2] == ["drone_command", "slam_reset"]  # take off and drop any ground map
    comm.sm.state = _S.HOVERING  # as after autoInit
    comm.request(_C.START, CommandSource.STATION)
    run(20, 2000, good=False)  # poor tracking: no request
    assert asked == []
    run(2000, 4000, good=True)  # tracking well, but no metric map yet: still no request
    assert asked == []
    bus.publish("/slam/points", PointCloud(Header(0, 4000 * MS, "map"), np.ones((5, 3))))
    run(4000, 5000, good=False)  # a map, tracking poor again
    t_bar = 5000 + 20 * (m.regained_frames - 1)
    run(5000, t_bar, good=True)  # one good frame short of the bar
    assert asked == []
    run(t_bar, 30_000, good=True)
    assert len(asked) == 1 + m.nothing_retries  # the activating answer did not count
    assert comm.sm.state in (_S.LANDING, _S.LANDED) and comm.sm.reason is reason
    assert comm.executive.stop_reason == stop
    gaps_s = np.diff(asked) * 1e-9
    assert np.all(gaps_s >= m.nothing_wait_s - 1e-9)  # the map had time to grow in between


def test_auto_start_sends_itself_takeoff_and_start_on_the_first_tick():
    bus, comm, drone_cmds, results = make_comm(auto_start=True)
    bus.publish("/drone/navdata", nav(0))
    comm.tick(0)
    assert drone_cmds == ["takeoff"]
    assert [(r["command"], r["accepted"]) for r in results] == [("takeoff", True),
                                                                ("start", True)]


@pytest.mark.parametrize("state", list(MissionState))
def test_emergency_works_from_every_state(state):
    bus, comm, drone_cmds, results = make_comm(auto_start=False)
    bus.publish("/drone/navdata", nav(0))
    comm.executive.took_off = state is not _S.INITIALISING
    comm.sm.state = state
    comm.request(_C.EMERGENCY, CommandSource.STATION)
    assert results[-1]["accepted"] is True
    assert comm.sm.state in (_S.LANDING, _S.LANDED)  # at once, not on the next tick
    if comm.executive.took_off and state is not _S.LANDED:
        assert drone_cmds[-1] == "emergency"  # motors cut
    comm.tick(0)
    assert comm.sm.state in (_S.LANDING, _S.LANDED)


@pytest.mark.parametrize("cmd", [_C.EMERGENCY, _C.LAND])
def test_stop_during_take_off_waits_for_touchdown(cmd):
    """Found by the browser test: Emergency (or Land) while navdata still says TAKING_OFF
    (1 m up, not yet 'airborne' for autoInit) must not declare LANDED at once -- the live
    loop stops simulating at LANDED, which left the drone frozen in the air."""
    bus, comm, drone_cmds, _ = make_comm(auto_start=False)
    bus.publish("/drone/navdata", nav(0, state=FlightState.LANDED))
    comm.request(_C.TAKEOFF, CommandSource.STATION)
    comm.tick(0)
    bus.publish("/drone/navdata", nav(10 * MS, state=FlightState.TAKING_OFF))
    comm.request(cmd, CommandSource.STATION)
    for k in range(2, 20):
        bus.clock.set_ns(k * 10 * MS)
        bus.publish("/drone/navdata", nav(k * 10 * MS, state=FlightState.EMERGENCY))
        comm.tick(k * 10 * MS)
    assert comm.sm.state is _S.LANDING  # falling / landing: not yet on the floor
    assert drone_cmds[-1] == ("emergency" if cmd is _C.EMERGENCY else "land")
    bus.publish("/drone/navdata", nav(200 * MS, state=FlightState.LANDED))
    comm.tick(200 * MS)
    assert comm.sm.state is _S.LANDED


class FakeSession:
    mode = "live"

    def __init__(self, bus: Bus, comm) -> None:
        self.bus, self.comm = bus, comm

    def submit(self, req: CommandRequest) -> str | None:
        self.comm.request(req.command, req.source, authorised=req.authorised,
                          client=req.client, reason=req.reason)
        return None


def test_command_without_token_is_refused_visibly_and_logged():
    bus, comm, drone_cmds, _ = make_comm(auto_start=False)
    logged = []
    bus.subscribe(GROUND_COMMAND, lambda e: logged.append((e.name, dict(e.detail))))
    server = StationServer(FakeSession(bus, comm), Hub(), "secret", StationConfig())
    reply = server.on_message(json.dumps({"type": "command", "command": "takeoff"}), "viewer",
                              "peer")
    assert reply["ok"] is False and "token" in reply["text"]
    assert logged[0][0] == "operator_command" and logged[0][1]["authorised"] is False
    assert logged[1][0] == "command_result" and logged[1][1]["accepted"] is False
    assert not comm.executive.took_off and drone_cmds == []
    ok = server.on_message(json.dumps({"type": "command", "command": "takeoff",
                                       "token": "secret"}), "viewer", "peer")
    assert ok["ok"] is True and comm.executive.took_off
    bad = server.on_message(json.dumps({"type": "command", "command": "fly"}), "operator", "p")
    assert bad["ok"] is False and "unknown command" in bad["text"]
    assert server.on_message(b"{not json", "operator", "p")["ok"] is False


def test_grid_image_is_north_up_with_visited_cells():
    data = np.full(6, -1, np.int8)
    data[0], data[5] = 0, 100  # (col 0, row 0) free, (col 2, row 1) occupied; 3 x 2 grid
    g = OccupancyGrid(Header(0, 0, "map"), 0.5, 3, 2, (-1.0, -1.0), data)
    img = pl.grid_rgba(g)
    assert img.shape == (2, 3, 4)
    assert tuple(img[1, 0]) == pl.FREE and tuple(img[0, 2]) == pl.OCCUPIED  # row 0 at bottom
    assert tuple(img[0, 0]) == pl.UNKNOWN
    v = GridCells(Header(0, 0, "map"), 0.5, 0.5, np.array([[-0.75, -0.75]]))
    assert tuple(pl.grid_rgba(g, v)[1, 0]) == pl.VISITED
    assert pl.free_area_m2(g) == pytest.approx(0.25)


def test_projected_map_points_land_on_their_pixels():
    cam = ardrone_front_camera()
    T = np.eye(4)
    T[:3, 3] = (0.5, -0.2, 1.0)  # camera pose in the SLAM world
    px_true = np.array([[100.0, 50.0], [320.0, 180.0], [600.0, 300.0]])
    rays = np.c_[cam.undistort_points(px_true), np.ones(3)] * 2.0
    world = rays + T[:3, 3]
    behind = np.array([[0.5, -0.2, -3.0]])
    px = pl.project_map_points(np.vstack([world, behind]), T, cam, 100)
    np.testing.assert_allclose(px, px_true, atol=0.05)


def _tiny_frame(t_ns: int) -> Image:
    rng = np.random.default_rng(t_ns)
    return Image(Header(0, t_ns, "camera"), rng.integers(0, 255, (360, 640, 3), np.uint8))


class SynthSession:
    """A 50 Hz 'mission' loop publishing camera frames on a bus, measured per tick."""

    mode = "live"

    def __init__(self) -> None:
        self.clock = SimClock()
        self.bus = Bus(self.clock, mission_registry())
        self.cfg = StationConfig(port=0, camera_hz=30.0, telemetry_hz=30.0)
        self.tap = StationTap(self.bus, self.cfg)
        self.camera = ardrone_front_camera()
        self.frames = [_tiny_frame(i) for i in range(8)]  # noisy: JPEGs of ~200 kB

    def run(self, seconds: float) -> np.ndarray:
        ticks = []
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end:
            t0 = time.perf_counter()
            self.i = i = getattr(self, "i", 0) + 1
            self.clock.set_ns(i * 20 * MS)
            f = self.frames[i % 8]
            self.bus.publish("/drone/image", Image(Header(i, i * 20 * MS, "camera"), f.data))
            ticks.append(time.perf_counter() - t0)
            time.sleep(max(0.0, 0.02 - (time.perf_counter() - t0)))
        return np.array(ticks) * 1e3

    def extras(self):
        return {}

    def camera_frame(self):
        img = self.tap.latest["/drone/image"].msg
        return None if img is None else (pl.jpeg_bytes(img, 90), img.header.stamp_ns)

    def advance(self):
        pass

    def submit(self, req):
        return None

    def close(self):
        pass

    def land_and_stop(self):
        pass


def test_a_client_that_reads_nothing_does_not_slow_the_loop_or_grow_memory():
    """Bound (docs/station.md): the loop's tick stays within 2 ms (median) of the run without
    the client; the server holds at most write_limit + one payload for the stalled client."""
    session = SynthSession()
    app = StationApp(session, session.cfg).start()
    try:
        base = session.run(3.0)
        s = _stalled_client(app.port)
        time.sleep(0.5)
        stalled = session.run(6.0)
        stats = app.server_stats()
        assert stats is not None and stats["connections"] == 1  # the stalled client
        assert stats["pid"] != os.getpid()  # served by its own process, not the loop's
        buffered = stats["max_buffered_bytes"]
        biggest = max(len(p) for p in (app.hub.latest(k) for k in ("camera", "telemetry")) if p)
        sent = app.producer.step_ms
        assert len(sent) > 100  # the producer kept producing (~30 payload rounds a second)
        assert np.median(stalled) < np.median(base) + 2.0, (np.median(base), np.median(stalled))
        assert np.percentile(stalled, 99) < 20.0  # never one blocked tick (a 20 ms period)
        assert buffered <= session.cfg.write_limit_bytes + biggest + 4096, buffered
        s.close()
    finally:
        app.stop(land=False)


def test_static_page_and_404():
    import urllib.error
    import urllib.request

    session = SynthSession()
    app = StationApp(session, session.cfg).start()
    try:
        base = f"http://127.0.0.1:{app.port}"
        html = urllib.request.urlopen(base + "/").read().decode()
        assert "btn-emergency" in html and "station.js" in html
        js = urllib.request.urlopen(base + "/station.js")
        assert "javascript" in js.headers["Content-Type"]
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + "/../../etc/passwd")
        assert err.value.code == 404
    finally:
        app.stop(land=False)


def test_station_thread_safety_smoke():
    """Commands from the asyncio thread only enqueue; the queue is drained by the loop."""
    from monoexplore.station.live import pace_sleep_s

    assert pace_sleep_s(1.0, 0.4, 1.0) == pytest.approx(0.6)
    assert pace_sleep_s(1.0, 2.0, 1.0) == 0.0
    assert pace_sleep_s(2.0, 0.5, 2.0) == pytest.approx(0.5)
    assert threading.current_thread() is threading.main_thread()


def test_replay_shows_the_recorded_probe_and_the_overlay_at_the_ekf_pose(tmp_path):
    """Gap 4: keyframes/scale (the live probe, written by the station into its recording on
    /station/probe) and the camera overlay (map-frame points at the recorded EKF pose) come
    back in a replay; the mission's own bus is unchanged (no /station/probe topic on it)."""
    from monoexplore.bus import McapRecorder
    from monoexplore.geometry.transforms import R_BODY_CAM, make_T, rpy_to_matrix, rpy_to_quat
    from monoexplore.messages import PoseStamped
    from monoexplore.station.producer import Producer
    from monoexplore.station.replay import ReplaySession
    from monoexplore.station.topics import PROBE, PROBE_EVENT, RecordingView, has_topic

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    cam = ardrone_front_camera()
    pos, yaw = np.array([1.0, 2.0, 1.1]), 0.4
    T_map_cam = make_T(rpy_to_matrix(0.0, 0.0, yaw) @ R_BODY_CAM, pos)
    px_true = np.array([[100.0, 50.0], [320.0, 180.0], [600.0, 300.0]])
    rays = np.c_[cam.undistort_points(px_true), np.ones(3)] * 2.5
    pts_map = rays @ T_map_cam[:3, :3].T + pos
    rec = McapRecorder(tmp_path / "run.mcap", RecordingView(bus))  # type: ignore[arg-type]
    rec.start()
    for k, t_ms in enumerate((100, 600)):
        t = t_ms * MS
        clock.set_ns(t)
        bus.publish("/slam/points", PointCloud(Header(k, t, "map"), pts_map))
        bus.publish("/ekf/pose", PoseStamped(Header(k, t, "map"), tuple(pos),
                                             rpy_to_quat(0.0, 0.0, yaw)))
        bus.publish("/drone/image", Image(Header(k, t, "camera"),
                                          np.full((360, 640, 3), 90, np.uint8)))
        rec.record(PROBE, Event(Header(k, t, "map"), PROBE_EVENT, {
            "keyframes": 7 + k, "scale": 1.25, "scale_accuracy": 0.8}), t)
    rec.close()
    assert not has_topic(bus.registry, PROBE)
    session = ReplaySession(tmp_path / "run.mcap", StationConfig())
    session.seek(0.6)
    assert session.extras()["probe"]["keyframes"] == 8
    hub = Hub()
    producer = Producer(session, hub, StationConfig())
    assert producer.telemetry(session.tap)["probe"]["scale"] == 1.25
    producer.step(now=0.0)
    cam_msg = json.loads(hub.latest("camera"))
    assert cam_msg["features_at"] == "EKF pose"
    np.testing.assert_allclose(cam_msg["features"], px_true, atol=0.1)  # JSON: 0.1 px rounding


def test_a_live_session_flies_and_records_the_given_config(tmp_path):
    import dataclasses

    from monoexplore.mission.config import MissionConfig, load_mission_config
    from monoexplore.station.live import LiveSession

    base = MissionConfig()
    cfg = dataclasses.replace(base, mission=dataclasses.replace(base.mission,
                                                                blind_wait_s=5.0))
    session = LiveSession("airlab", 1, tmp_path / "run", None, cfg)
    assert session.mcfg == cfg
    assert not (tmp_path / "run").exists()  # nothing before the station listens
    session.prepare()  # (start() does it first)
    assert load_mission_config(tmp_path / "run" / "config.yaml") == cfg
    assert "blind_wait_s: 5.0" in session._meta["config_yaml"]


def test_station_refuses_a_bad_config_before_serving(tmp_path, capsys):
    from monoexplore.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("station: {}\n")
    assert main(["station", "--config", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "unknown config key(s): station" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_twenty_churning_viewers_and_a_stalled_one_never_slow_the_loop_or_command():
    """Issue 14 item 5 (the synthetic 50 Hz loop): 20 viewers connecting, reading, trying to
    command with a wrong or no token and dropping, in a loop, plus one client that never
    reads. The loop's median tick stays within the bound of docs/station.md (2 ms of the run
    without them, no tick over a period at the 99th percentile), the server's connections
    come back to the stalled one, and no viewer's command ever reached the drone."""
    import resource

    session = SynthSession()
    commands: list[object] = []
    session.submit = commands.append  # the requests the server hands to the mission
    app = StationApp(session, session.cfg).start()
    try:
        base = session.run(3.0)
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        stalled = _stalled_client(app.port)
        stop, tries = threading.Event(), []
        churn = threading.Thread(target=_churning_viewers, args=(app.port, 20, stop, tries))
        churn.start()
        loaded = session.run(12.0)
        stop.set()
        churn.join(30)
        time.sleep(1.0)
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        roles = [t for t in tries if not t.startswith("error")]
        assert len(roles) >= 40 and set(roles) == {"viewer"}, tries[:10]  # they came and went
        # every viewer's command reached the mission refused (logged there), none authorised
        assert commands and all(c.authorised is False for c in commands)
        assert np.median(loaded) < np.median(base) + 2.0, (np.median(base), np.median(loaded))
        assert np.percentile(loaded, 99) < 20.0
        assert app.server_stats()["connections"] == 1  # only the stalled client is left
        assert (rss1 - rss0) / 1024 < 100  # MB: no per-connection leak
        stalled.close()
    finally:
        app.stop(land=False)


def test_the_station_prints_its_tokened_url_at_once_when_stdout_is_not_a_terminal(tmp_path):
    """Issue 12's new-user defect: `monoexplore station > station.log` must show the tokened
    URL while the station runs (someone who starts it from a script reads it from the file),
    not when it exits. Stdout here is a pipe; the line must arrive before the station stops."""
    import os
    import select
    import subprocess
    import sys

    from monoexplore.bus import McapRecorder
    from monoexplore.messages import PoseStamped
    from monoexplore.station.topics import RecordingView

    clock = SimClock()
    bus = Bus(clock, mission_registry())
    rec = McapRecorder(tmp_path / "run.mcap", RecordingView(bus))  # type: ignore[arg-type]
    rec.start()
    for k in range(3):
        clock.set_ns(k * 100 * MS)
        bus.publish("/ekf/pose", PoseStamped(Header(k, k * 100 * MS, "map"), (0.0, 0.0, 1.0),
                                             (0.0, 0.0, 0.0, 1.0)))
    rec.close()
    proc = subprocess.Popen([sys.executable, "-m", "monoexplore.cli", "station", "--port", "0",
                             "--replay", str(tmp_path / "run.mcap")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env={  # buffered, as for a user
                                k: v for k, v in os.environ.items()
                                if k != "PYTHONUNBUFFERED"})
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "no line on stdout within 30 s"
        line = proc.stdout.readline().decode()
        assert proc.poll() is None  # still serving
        assert "open http://127.0.0.1:" in line and "?token=" in line
    finally:
        proc.terminate()
        proc.wait(20)


def test_refused_commands_reach_the_mission_at_a_bounded_rate(monkeypatch):
    """Issue 14 item 5: commands without a valid token are logged by the mission one by one
    only up to ``refused_log_per_s``; beyond it the server refuses them itself (same reply),
    counts them, and the next one it hands on says how many were not logged. The operator's
    commands are never limited."""
    import monoexplore.station.server as server_mod
    from monoexplore.station.config import StationConfig
    from monoexplore.station.hub import Hub
    from monoexplore.station.server import NO_TOKEN, StationServer

    now = [100.0]
    monkeypatch.setattr(server_mod.time, "monotonic", lambda: now[0])
    submitted: list[object] = []

    class _Sink:
        mode = "live"

        def submit(self, req):
            submitted.append(req)
            return None

    srv = StationServer(_Sink(), Hub(), "the-token", StationConfig(refused_log_per_s=2.0))
    wrong = {"type": "command", "command": "takeoff", "token": "wrong"}
    replies = [srv.on_command(wrong, "viewer", "127.0.0.1:4000") for _ in range(50)]
    assert all(r == {"type": "reply", "ok": False, "command": "takeoff", "text": NO_TOKEN}
               for r in replies)  # every viewer gets the same refusal
    assert len(submitted) == 1 and srv.refused_unlogged == 49  # the first, then the bucket
    assert all(not r.authorised for r in submitted)
    ok = srv.on_command({"type": "command", "command": "takeoff"}, "operator", "127.0.0.1:1")
    assert ok["ok"] and submitted[-1].authorised  # the operator: never limited
    now[0] += 1.0  # a second later: two more may be logged, the first says what was not
    srv.on_command(wrong, "viewer", "127.0.0.1:4001")
    assert submitted[-1].reason == NO_TOKEN + " (+49 more refused by the station, not logged)"
    srv.on_command(wrong, "viewer", "127.0.0.1:4002")
    assert submitted[-1].reason == NO_TOKEN and len(submitted) == 4


def test_a_viewer_reconnect_storm_is_turned_away_before_its_handshake(monkeypatch):
    """Issue 14 item 5: new viewer sessions are admitted at most ``viewer_sessions_per_s``
    a second (bursts of one second's worth); beyond it the upgrade request is answered 503
    before any handshake or payload; the operator's (the session token) always gets in."""
    from websockets.datastructures import Headers
    from websockets.http11 import Request

    import monoexplore.station.server as server_mod
    from monoexplore.errors import ConfigError
    from monoexplore.station.config import StationConfig
    from monoexplore.station.hub import Hub
    from monoexplore.station.server import BUSY, StationServer

    now = [100.0]
    monkeypatch.setattr(server_mod.time, "monotonic", lambda: now[0])
    srv = StationServer(None, Hub(), "the-token", StationConfig(viewer_sessions_per_s=3.0))

    def upgrade(query: str = ""):
        return srv.process_request(None, Request(f"/ws{query}", Headers()))

    assert [upgrade("?token=wrong") is None for _ in range(5)] == [True] * 3 + [False] * 2
    busy = upgrade()
    assert busy.status_code == 503 and busy.body == BUSY.encode()
    assert srv.viewers_turned_away == 3
    assert all(upgrade("?token=the-token") is None for _ in range(10))  # never limited
    now[0] += 1.0  # a second later: three more
    assert [upgrade() is None for _ in range(4)] == [True] * 3 + [False]
    page = srv.process_request(None, Request("/", Headers()))
    assert page.status_code == 200  # the page itself is never limited
    with pytest.raises(ConfigError, match=r"station\.viewer_sessions_per_s"):
        StationConfig(viewer_sessions_per_s=0.0)


def _ws_command(port: int, query: str, command: str) -> dict:
    """Connect, read the hello, send one command; the server's reply."""
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{port}/ws{query}", open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=10))["type"] == "hello"
        ws.send(json.dumps({"type": "command", "command": command}))
        while True:
            msg = json.loads(ws.recv(timeout=10))
            if msg["type"] == "reply":
                return msg


def test_commands_cross_to_the_session_and_back_through_the_server_process():
    """The server runs in its own process: an operator's command reaches the session's
    submit in this one (authorised) and the session's refusal comes back as the reply's
    text; a viewer's reaches it refused and is answered without waiting for the mission."""
    session = SynthSession()
    got: list[CommandRequest] = []

    def submit(req: CommandRequest) -> str | None:
        got.append(req)
        return "refused: not now" if req.command is OperatorCommand.LAND else None

    session.submit = submit
    app = StationApp(session, session.cfg).start()
    try:
        assert app.server_stats()["pid"] != os.getpid()
        ok = _ws_command(app.port, f"?token={app.token}", "takeoff")
        assert ok["ok"] is True and ok["command"] == "takeoff"
        no = _ws_command(app.port, f"?token={app.token}", "land")
        assert no["ok"] is False and no["text"] == "refused: not now"
        viewer = _ws_command(app.port, "", "takeoff")
        assert viewer["ok"] is False and viewer["text"] == NO_TOKEN
        deadline = time.monotonic() + 5.0
        while len(got) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [(r.command, r.authorised) for r in got] == [
            (OperatorCommand.TAKEOFF, True), (OperatorCommand.LAND, True),
            (OperatorCommand.TAKEOFF, False)]
    finally:
        app.stop(land=False)
    assert not app.server.alive


def test_the_loop_flies_on_when_the_server_process_dies():
    """A killed server process takes the station away, not the mission: the loop keeps its
    ticks, the producer keeps producing (into nothing), and stop() still returns."""
    session = SynthSession()
    app = StationApp(session, session.cfg).start()
    try:
        base = session.run(1.0)
        app.server.process.kill()
        app.server.process.join(5.0)
        after = session.run(2.0)
        assert not app.server.alive and app.server_stats() is None
        assert len(after) > 0.8 * 2 * len(base)  # still ~50 ticks a second
        assert np.median(after) < np.median(base) + 2.0
    finally:
        t0 = time.monotonic()
        app.stop(land=False)
        assert time.monotonic() - t0 < 10.0
