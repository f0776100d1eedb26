"""Thin harnesses around the cores, publishing and subscribing on the bus (thesis §4.2).

Each node passes its core only sensor messages (or messages derived from them); nothing here
reads ground truth. All callbacks run inline inside ``Bus.publish`` (deterministic under the
simulation clock); the SLAM mapper is the one real thread (PTAM's), unless ``inline_mapper``.

| node | in | out |
|---|---|---|
| DroneNode | /cmd_vel, /events(drone_command) | /drone/image, /drone/navdata, /drone/altimeter |
| SlamNode | /drone/image, /events(slam_reset) | /slam/pose, /slam/status, /slam/map |
| FusionNode | /drone/navdata, /drone/altimeter, /cmd_vel, /slam/pose, /slam/status, /slam/map | /ekf/pose, /slam/points, /events |
| ControlNode | (commands from the communication node) | /cmd_vel |
| ExplorationNode | /slam/points, /ekf/pose, /slam/status, /drone/altimeter, /planner/strategy, /events | /planner/strategy, /map/occupancy, /map/visited, /events |
"""  # noqa: E501

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from monoexplore.bus import Bus, Latest, Liveness
from monoexplore.control import AltitudeCheckConfig, PidController, Waypoint
from monoexplore.control.altitude_check import altitude_check_step
from monoexplore.control.disturbance import DisturbanceConfig, DisturbanceObserver
from monoexplore.drone.faults import FaultyDrone
from monoexplore.drone.interface import Drone
from monoexplore.errors import SensorError
from monoexplore.explore import DronePose, Planner
from monoexplore.explore.blank_view import BlankViewConfig, blank_fraction
from monoexplore.explore.config import RayEnds
from monoexplore.explore.decision import DecisionKind
from monoexplore.explore.floor_view import FloorView, FloorViewConfig
from monoexplore.fusion import SlamObservation, StateEstimator
from monoexplore.fusion.types import FilterState, FusionEvent, S
from monoexplore.geometry.camera import CameraModel
from monoexplore.geometry.transforms import matrix_to_quat, quat_to_matrix, to_body, to_map
from monoexplore.messages import (
    Altimeter,
    CmdVel,
    DroneState,
    Event,
    FlightState,
    Header,
    Image,
    Navdata,
    OccupancyGrid,
    Path,
    PointCloud,
    PoseStamped,
    SlamReport,
    Strategy,
)
from monoexplore.mission.commands import DroneAction, DroneCommand
from monoexplore.mission.config import FaultConfig
from monoexplore.mission.events import (  # noqa: F401 (re-exported: the nodes' event names)
    BLANK_VIEW_CONFLICT,
    BLIND_TURN,
    BLIND_TURN_END,
    DISTURBANCE_ENGAGED,
    DISTURBANCE_RELEASED,
    DRONE_COMMAND,
    DRONE_LINK,
    FAULT,
    FRAME_REJECTED,
    LOOK_FAILED,
    NAVDATA_CORRECTED,
    NOTHING_TO_EXPLORE,
    SLAM_RESET,
    SPEED_BRAKE,
    TASK_FAILED,
)
from monoexplore.mission.scale_recovery import scale_trusted
from monoexplore.slam import Slam, TrackResult

log = logging.getLogger("monoexplore.mission")

_TOPIC = {Image: "/drone/image", Navdata: "/drone/navdata", Altimeter: "/drone/altimeter"}


def now_header(bus: Bus, frame: str = "map") -> Header:
    """The header of a message the mission sends now (events, transitions, drone commands)."""
    return Header(0, bus.clock.now_ns(), frame)


def event(bus: Bus, name: str, detail: dict | None = None, frame: str = "map") -> Event:
    return Event(now_header(bus, frame), name, dict(detail or {}))


class NavdataSpikeGuard:
    """(ours, issue 14) Velocity spikes out of navdata, at the mission's edge: a packet whose
    (vx, vy) or vz jumps by more than ``max_jump_mps`` from the last accepted one carries the
    last accepted velocities instead (the rest of it -- attitude, altitude, state, battery --
    as it came); ``hold`` such packets in a row are a real change (a bump), believed from
    then on. A non-finite packet passes (the filter refuses it by name). ``max_jump_mps`` 0
    turns it off."""

    def __init__(self, max_jump_mps: float, hold: int) -> None:
        self.max_jump_mps, self.hold = max_jump_mps, hold
        self._last: tuple[float, float, float] | None = None
        self._run = 0
        self.rejected = 0

    def __call__(self, m: Navdata) -> Navdata:
        v = (m.vx_mps, m.vy_mps, m.vz_mps)
        if self.max_jump_mps <= 0 or not all(map(math.isfinite, v)):
            return m
        last = self._last
        if last is not None and self._run + 1 < self.hold and (
                math.hypot(v[0] - last[0], v[1] - last[1]) > self.max_jump_mps
                or abs(v[2] - last[2]) > self.max_jump_mps):
            self._run += 1
            self.rejected += 1
            return dataclasses.replace(m, vx_mps=last[0], vy_mps=last[1], vz_mps=last[2])
        self._last, self._run = v, 0
        return m


class DroneNode:
    """The drone (simulator or hardware) on the bus, with optional fault injection and the
    navdata spike guard."""

    def __init__(self, bus: Bus, drone: Drone, faults: FaultConfig | None = None,
                 fault_hooks: object | None = None,
                 spike_guard: NavdataSpikeGuard | None = None) -> None:
        self.spike_guard = spike_guard or NavdataSpikeGuard(0.0, 1)
        self._spikes_told, self._spikes_told_ns = 0, -(10**18)
        self.faults = faults or FaultConfig()
        # (issue 14) scheduled faults on the messages and commands (the camera blackout
        # among them): the nodes see a bad day; ``fault_hooks`` (the simulator's) let a
        # fault act on the vehicle itself (wind, a killed render worker)
        scheduled = self.faults.scheduled()
        self.injector = (FaultyDrone(drone, scheduled, self.faults.seed, fault_hooks)
                         if scheduled else None)
        self.bus, self.drone = bus, (self.injector or drone)
        # (issue 15) a hardware link's own events (link lost, landing on it, back)
        self._link_events = getattr(drone, "link_events", None)
        self.takeoff_ns: int | None = None
        self._reset_done = False
        bus.subscribe("/cmd_vel", self.drone.send)
        bus.subscribe("/events", self._on_event)

    def _on_event(self, e: Event) -> None:
        if e.name != DRONE_COMMAND:
            return
        action = DroneCommand.from_event(e).action
        if action is DroneAction.TAKEOFF:
            self.takeoff_ns = self.bus.clock.now_ns()
            self.drone.takeoff()
        elif action is DroneAction.LAND:
            self.drone.land()
        else:  # EMERGENCY, the operator's: cut the motors
            self.drone.emergency()

    def _inject_reset(self) -> None:
        """The ``slam_reset_s`` fault: the SLAM loses its map once, as after a failed
        relocalisation (new map id, no scale, no alignment)."""
        f = self.faults
        if f.slam_reset_s is None or self.takeoff_ns is None or self._reset_done:
            return
        if (self.bus.clock.now_ns() - self.takeoff_ns) * 1e-9 >= f.slam_reset_s:
            self._reset_done = True
            self.bus.publish("/events", event(self.bus, SLAM_RESET, {"fault": True}))

    def step(self, duration_ns: int) -> None:
        self._inject_reset()
        for m in self.drone.spin(duration_ns):
            if isinstance(m, Navdata):
                m = self.spike_guard(m)
            self.bus.publish(_TOPIC[type(m)], m)
        self._tell_spikes()
        if callable(self._link_events):
            for t_ns, what in self._link_events():
                self.bus.publish("/events", event(self.bus, DRONE_LINK, {
                    "what": what, "at_s": round(t_ns * 1e-9, 3)}))
        if self.injector is not None:
            for tr in self.injector.transitions():
                self.bus.publish("/events", Event(Header(0, tr.stamp_ns, "base_link"), FAULT, {
                    **tr.spec.describe(), "started": tr.started}))

    def _tell_spikes(self) -> None:
        """At most one ``navdata_corrected`` event a second: how many packets were corrected."""
        g, now = self.spike_guard, self.bus.clock.now_ns()
        if g.rejected > self._spikes_told and now - self._spikes_told_ns >= 1_000_000_000:
            self.bus.publish("/events", event(self.bus, NAVDATA_CORRECTED, {
                "corrected": g.rejected - self._spikes_told, "total": g.rejected}))
            self._spikes_told, self._spikes_told_ns = g.rejected, now


def pose_from_T(T: np.ndarray, header: Header) -> PoseStamped:
    return PoseStamped(header, tuple(float(v) for v in T[:3, 3]), matrix_to_quat(T[:3, :3]))


def T_from_pose(p: PoseStamped) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(p.orientation)
    T[:3, 3] = p.position
    return T


class BlankViewNode:
    """The blank-view cue (``explore/blank_view.py``) on the camera, at most every period."""

    def __init__(self, bus: Bus, cfg: BlankViewConfig, period_ns: int = 100_000_000) -> None:
        self.bus, self.cfg, self.period = bus, cfg, period_ns
        self._last_ns = -(10**18)
        bus.subscribe("/drone/image", self._on_image)

    def _on_image(self, img: Image) -> None:
        t = img.header.stamp_ns
        if t - self._last_ns < self.period:
            return
        self._last_ns = t
        f = blank_fraction(img.data, self.cfg)
        self.bus.publish("/perception/blank_view", Event(Header(0, t, "camera"), "blank_view",
                                                         {"blank_fraction": round(f, 3)}))


class FloorViewNode:
    """The floor-plane test (explore/floor_view.py) on the bus: each trusted view's camera
    pose and the frame it was measured in; floor points out on /perception/floor_points."""

    def __init__(self, bus: Bus, camera: CameraModel, cfg: FloorViewConfig) -> None:
        self.bus, self.cfg = bus, cfg
        self.floor = FloorView(camera, cfg)
        self._images: deque[Image] = deque(maxlen=8)
        self.origin: Latest = bus.subscribe_latest("/slam/view_origin")
        self._last_ns = -(10**18)
        if cfg.enabled:
            bus.subscribe("/drone/image", self._images.append)
            bus.subscribe("/slam/view_points", self._on_view)

    def _on_view(self, c: PointCloud) -> None:
        o: PoseStamped | None = self.origin.msg
        t = c.header.stamp_ns
        if o is None or o.header.stamp_ns != t or t - self._last_ns < self.cfg.period_ms * 1e6:
            return
        img = next((i for i in reversed(self._images) if i.header.stamp_ns == t), None)
        if img is None:
            return
        self._last_ns = t
        pts = self.floor.add(self.floor.prepare(img.data, t, T_from_pose(o)))
        self.bus.publish("/perception/floor_points",
                         PointCloud(Header(c.header.seq, t, "map"), pts))


class SlamNode:
    """PTAM on /drone/image: the pose (SLAM frame) and a status per frame, the map on change.

    ``threaded`` (a wall clock: a hardware backend) -- the thesis's tracking thread: frames go
    to a tracker thread of their own (only the newest is kept: a frame the tracker had no
    time for is skipped and counted), and what it produces is published by the mission's
    loop at its next tick (:meth:`drain`), so the loop never waits on the SLAM -- through the
    Tello emulator the first map's creation (two adjustments in the tracker) stopped the
    loop 3.4 s and the mission landed on stale navdata. Lockstep (the simulator, tests):
    each frame is tracked inside its publish, deterministically."""

    def __init__(self, bus: Bus, slam: Slam, cloud_period_ns: int,
                 max_mapping_lag_ns: int | None = None, seen_period_ns: int = 200_000_000,
                 threaded: bool = False) -> None:
        self.bus, self.slam, self.period = bus, slam, cloud_period_ns
        self.seen_period = seen_period_ns
        self._seen_ns = -(10**18)
        self.max_lag_ns = max_mapping_lag_ns
        self.track_ms: list[float] = []
        self.rejected_frames = 0  # frames the SLAM refused (wrong size, stamp out of order)
        self.skipped_frames = 0  # (threaded) frames replaced by a newer one before tracking
        self.mapper_waits, self.mapper_wait_s = 0, 0.0
        self._backlog_since: int | None = None
        self.last: TrackResult | None = None
        self._map_version, self._map_sent_ns, self._seq = -1, -(10**18), 0
        self.threaded = threaded
        self._outbox: deque[tuple[str, object]] = deque()
        self._cv = threading.Condition()
        self._pending: Image | None = None
        self._reset_requested = self._stopping = False
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._run, name="slam-tracker", daemon=True)
            self._thread.start()
        bus.subscribe("/drone/image", self._on_image)
        bus.subscribe("/events", self._on_event)

    def _on_event(self, e: Event) -> None:
        if e.name != SLAM_RESET:
            return
        if self.threaded:  # the tracker thread resets before its next frame
            with self._cv:
                self._reset_requested = True
                self._cv.notify()
        else:
            self._reset()

    def _reset(self) -> None:
        self.slam.reset()
        self._map_version = -1

    def _bound_mapping_lag(self) -> None:
        """Wait for the mapper if a keyframe has waited longer than the lag bound (sim time)."""
        if self.max_lag_ns is None:
            return
        now = self.bus.clock.now_ns()
        if self.slam.mapping_backlog == 0:
            self._backlog_since = None
        elif self._backlog_since is None:
            self._backlog_since = now
        elif now - self._backlog_since > self.max_lag_ns:
            t0 = time.perf_counter()
            self.slam.wait_for_mapper()
            self.mapper_waits += 1
            self.mapper_wait_s += time.perf_counter() - t0
            self._backlog_since = None

    def _on_image(self, img: Image) -> None:
        if not self.threaded:
            self._bound_mapping_lag()
            self._track(img, self.bus.publish)
            return
        with self._cv:
            if self._pending is not None:
                self.skipped_frames += 1
            self._pending = img
            self._cv.notify()

    def drain(self) -> None:
        """(threaded) Publish what the tracker thread produced since the last call, in order;
        a no-op in lockstep (everything was published with its frame)."""
        while self._outbox:
            topic, msg = self._outbox.popleft()
            self.bus.publish(topic, msg)

    def _run(self) -> None:
        while True:
            with self._cv:
                while not (self._stopping or self._reset_requested or self._pending):
                    self._cv.wait()
                if self._stopping:
                    return
                reset, self._reset_requested = self._reset_requested, False
                img, self._pending = self._pending, None
            try:
                if reset:
                    self._reset()
                if img is not None:
                    self._track(img, self._queue)
            except Exception as exc:  # the loop must go on: no status = tracking lost
                log.exception("slam tracker thread failed")
                self.error = exc
                return

    def close(self) -> None:
        """Stop the tracker thread (threaded); it finishes the frame it is on."""
        if self._thread is None:
            return
        with self._cv:
            self._stopping = True
            self._cv.notify()
        self._thread.join(timeout=10.0)
        self._thread = None

    def _queue(self, topic: str, msg: object) -> None:
        """(threaded) A message for the loop's next :meth:`drain`."""
        self._outbox.append((topic, msg))

    def _track(self, img: Image, publish: Callable[[str, object], None]) -> None:
        """Track one frame and ``publish`` what it produces (the bus, or the outbox)."""
        t0 = time.perf_counter()
        try:
            r = self.slam.process(img)
        except SensorError as exc:  # (issue 14) a frame the SLAM cannot take (wrong size,
            # a stamp out of order): dropped and said, never the end of the mission -- a
            # garbage frame of the wrong size stopped the loop before (bench faults)
            self.rejected_frames += 1
            publish("/events", event(self.bus, FRAME_REJECTED, {
                "reason": str(exc), "stamp_ns": int(img.header.stamp_ns)}))
            return
        self.track_ms.append((time.perf_counter() - t0) * 1e3)
        self.last, self._seq = r, self._seq + 1
        h = Header(self._seq, r.stamp_ns, "slam")
        if r.T_world_cam is not None:
            publish("/slam/pose", pose_from_T(r.T_world_cam, h))
        publish("/slam/status", SlamReport(h, r.state, r.quality, r.map_id, r.tracked,
                                           r.T_world_cam is not None,
                                           tuple(e.value for e in r.events)))
        self._seen(r, h, publish)
        now = self.bus.clock.now_ns()
        if r.map_version != self._map_version and now - self._map_sent_ns >= self.period:
            snap = self.slam.map_snapshot()
            self._map_version, self._map_sent_ns = r.map_version, now
            publish("/slam/map", PointCloud(h, snap.points.astype(float),
                                            snap.n_obs.astype(np.int32)))

    def _seen(self, r: TrackResult, h: Header,
              publish: Callable[[str, object], None]) -> None:
        """The points measured in a good frame (lines of sight), at most every seen period."""
        if (r.quality.value != "good" or r.seen_xyz is None or len(r.seen_xyz) == 0
                or r.T_world_cam is None or r.stamp_ns - self._seen_ns < self.seen_period):
            return
        self._seen_ns = r.stamp_ns
        publish("/slam/seen", PointCloud(h, np.asarray(r.seen_xyz, dtype=float)))


class FusionNode:
    """The EKF: sensors and SLAM in, /ekf/pose and the map-frame cloud out, events published."""

    def __init__(self, bus: Bus, estimator: StateEstimator, pose_period_ns: int,
                 max_scale_std: float | None = None) -> None:
        self.bus, self.est, self.period = bus, estimator, pose_period_ns
        # (issue 11) lines of sight only on a map with a trusted metric scale: an unscaled or
        # misaligned map would "prove" free space in the wrong place
        self.max_scale_std = max_scale_std
        self._slam_pose: Latest = bus.subscribe_latest("/slam/pose")
        self._raw: PointCloud | None = None
        self._pose_ns, self._seq = -(10**18), 0
        self._path: list[PoseStamped] = []
        self._path_ns = -(10**18)
        self._inputs = 0  # counts filter inputs: a memoised state is valid until the next one
        self._memo: tuple | None = None
        self._memo_now: tuple | None = None
        bus.subscribe("/drone/navdata", lambda m: self._emit(self.est.on_navdata(m)))
        bus.subscribe("/drone/altimeter", lambda m: self._emit(self.est.on_altimeter(m)))
        bus.subscribe("/cmd_vel", self._on_cmd)
        bus.subscribe("/slam/status", self._on_status)
        bus.subscribe("/slam/map", self._on_map)
        bus.subscribe("/slam/seen", self._on_seen)
        self._status_map_id: int | None = None

    def _on_cmd(self, cmd: CmdVel) -> None:
        self.est.on_cmd(cmd, self.bus.clock.now_ns())
        self._inputs += 1

    def _on_seen(self, c: PointCloud) -> None:
        """A frame's measured points and its camera, both in the map frame (same stamp), for
        the free-space rays; only while the SLAM map is the one the similarity belongs to."""
        sim, pose = self.est.slam_to_map, self._slam_pose.msg
        if (sim is None or pose is None or pose.header.stamp_ns != c.header.stamp_ns
                or self._status_map_id != self.est.link.map_id or not self._trusted()):
            return
        h = Header(c.header.seq, c.header.stamp_ns, "map")
        self.bus.publish("/slam/view_origin", pose_from_T(sim.camera_in_map(T_from_pose(pose)),
                                                          h))
        self.bus.publish("/slam/view_points", PointCloud(h, sim.apply(c.points)))

    def _on_status(self, s: SlamReport) -> None:
        self._status_map_id = s.map_id
        pose = self._slam_pose.msg
        has = s.has_pose and pose is not None and pose.header.stamp_ns == s.header.stamp_ns
        obs = SlamObservation.from_track(s.header.stamp_ns, T_from_pose(pose) if has else None,
                                         s.quality, s.map_id)
        self._emit(self.est.on_slam(obs))

    def _emit(self, events: list[Event]) -> None:
        self._inputs += 1
        for e in events:
            if e.name == FusionEvent.MAP_RESET:  # the old map's cloud must never get the new sim
                self._raw = None
            self.bus.publish("/events", e)
            if e.name in (FusionEvent.RESCALE, FusionEvent.ALIGNED, FusionEvent.RELOCATED):
                self._publish_cloud()

    def relocate(self, x: float, y: float, why: str, yaw: float | None = None) -> None:
        """The fused x, y (and yaw, if given) and the current map's alignment moved: an
        event (``StateEstimator.relocate``)."""
        self._emit(self.est.relocate(x, y, self.bus.clock.now_ns(), why, yaw))

    def check_altitude(self, cfg: AltitudeCheckConfig) -> None:
        """The thesis's altitude check (§5.3): the SLAM height more than
        ``cfg.max_difference_m`` from the altimeter's -> both recalibrated to the altimeter's
        (event ``height_recalibrated``)."""
        self._emit(altitude_check_step(self.est, self.bus.clock.now_ns(), cfg))

    def _on_map(self, cloud: PointCloud) -> None:
        self._raw = cloud
        self._publish_cloud()

    def _publish_cloud(self) -> None:
        sim = self.est.slam_to_map
        if self._raw is None or sim is None:
            return
        pts = sim.apply(self._raw.points) if len(self._raw.points) else np.zeros((0, 3))
        h = Header(self._raw.header.seq, self._raw.header.stamp_ns, "map")
        self.bus.publish("/slam/points", PointCloud(h, pts, self._raw.observations))

    def _trusted(self) -> bool:
        if self.max_scale_std is None:
            return True
        return scale_trusted(self.current(self.bus.clock.now_ns()), self.max_scale_std)

    def predicted(self, now_ns: int) -> FilterState:
        """The state when a command sent now acts (tum_ardrone's predicted pose, also what
        /ekf/pose carries). Memoised per stamp until the next filter input: every node of one
        tick shares one prediction (each costs ~1.3 ms)."""
        key = (now_ns, self._inputs)
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self.est.predicted_state(now_ns))
        return self._memo[1]

    def current(self, now_ns: int) -> FilterState:
        """The state at ``now_ns`` (safety checks, trust, the pose the station shows). With
        the simulator's identified 0 ms control delay it is :meth:`predicted` (the same
        memo); a hardware backend's delay (issue 12) makes them differ."""
        if self.est.commands.delay_ns == 0:
            return self.predicted(now_ns)
        key = (now_ns, self._inputs)
        if self._memo_now is None or self._memo_now[0] != key:
            self._memo_now = (key, self.est.state_now(now_ns))
        return self._memo_now[1]

    def tick(self, now_ns: int) -> None:
        if now_ns - self._pose_ns < self.period:
            return
        st = self.current(now_ns)
        if st.mode.value == "uninitialised":
            return
        self._pose_ns, self._seq = now_ns, self._seq + 1
        pose = st.to_pose_stamped(self._seq)
        self.bus.publish("/ekf/pose", pose)
        if now_ns - self._path_ns >= 1_000_000_000:  # /ekf/path: one pose a second, at 1 Hz
            self._path_ns = now_ns
            self._path.append(pose)
            self.bus.publish("/ekf/path", Path(Header(self._seq, now_ns, "map"),
                                               tuple(self._path)))


class ControlNode:
    """The PID on the predicted state; hover when there is no target, or navdata is stale."""

    def __init__(self, bus: Bus, fusion: FusionNode, pid: PidController,
                 min_range_m: float = 0.45, max_height_m: float | None = None,
                 vz_from_navdata: bool = False, brake_speed_mps: float | None = None,
                 brake_release_mps: float = 0.25,
                 disturbance: DisturbanceConfig | None = None) -> None:
        self.bus, self.fusion, self.pid, self.min_range_m = bus, fusion, pid, min_range_m
        self.max_height_m = max_height_m  # (ours) never climb above this (altimeter height)
        self.vz_from_navdata = vz_from_navdata  # (ours) the climb's D term on navdata vz
        # (ours, issue 14) faster than this over the ground (navdata): the firmware's own
        # hover brakes until below brake_release_mps, whatever the task wanted
        self.brake_speed_mps, self.brake_release_mps = brake_speed_mps, brake_release_mps
        self.braking, self.brakes = False, 0
        self.live = Liveness(bus, ["/drone/navdata"])
        self.altimeter: Latest = bus.subscribe_latest("/drone/altimeter")
        self.nav: Latest = bus.subscribe_latest("/drone/navdata")
        self._raw: CmdVel | None = None
        self._climb: float | None = None
        self._hover_xy = False
        # navdata odometry: optical-flow velocities integrated in the navdata yaw frame
        self._odom = np.zeros(2)
        self._anchor = np.zeros(2)
        self._nav_t: int | None = None
        bus.subscribe("/drone/navdata", self._integrate_odometry)
        # (ours, issue 14) a steady force on the hull, seen on navdata, cancelled by tilt
        dcfg = disturbance or DisturbanceConfig()
        self.disturbance = DisturbanceObserver(dcfg) if dcfg.enabled else None
        if self.disturbance is not None:
            bus.subscribe("/drone/navdata", self._observe)
        self.stale_hovers = self.low_climbs = self.high_descents = 0

    def _integrate_odometry(self, n: Navdata) -> None:
        t = n.header.stamp_ns
        if self._nav_t is not None and t > self._nav_t and math.isfinite(
                n.vx_mps + n.vy_mps + n.yaw_rad):
            dt = (t - self._nav_t) * 1e-9
            self._odom += dt * np.array(to_map((n.vx_mps, n.vy_mps), n.yaw_rad))
        self._nav_t = t

    def _observe(self, n: Navdata) -> None:
        d = self.disturbance
        assert d is not None
        was = d.engaged
        d.update(n)
        if d.engaged != was:
            w = d.force() if d.engaged else tuple(d.w)
            self.bus.publish("/events", event(
                self.bus, DISTURBANCE_ENGAGED if d.engaged else DISTURBANCE_RELEASED,
                {"accel_mps2": round(d.magnitude, 3),
                 "x_mps2": round(float(w[0]), 3), "y_mps2": round(float(w[1]), 3)}))

    def _compensated(self, cmd: CmdVel) -> CmdVel:
        """A command that flies on its tilt (not the firmware's hover) with the observed
        force cancelled (issue 14): the PID's, the odometry hold's, autoInit's moves."""
        n, d = self.nav.msg, self.disturbance
        if d is None or n is None or cmd.is_hover() or not math.isfinite(n.yaw_rad):
            return cmd
        return d.compensate(cmd, n.yaw_rad)

    def _odometry_hold(self) -> tuple[float, float]:
        """PD on the navdata odometry towards the anchor (tum_ardrone's tilt gains), in the
        heading frame: (forward, left) tilt commands."""
        n = self.nav.msg
        if n is None or not math.isfinite(n.vx_mps + n.vy_mps + n.yaw_rad):
            return 0.0, 0.0
        g = self.pid.gains
        e_fwd, e_left = to_body(self._anchor - self._odom, n.yaw_rad)
        out = []
        for err, v in ((e_fwd, n.vx_mps), (e_left, n.vy_mps)):
            out.append(min(g.max_rp, max(-g.max_rp, g.kp_rp * err - g.kd_rp * v)))
        return out[0], out[1]

    def _pid_state(self, now_ns: int) -> FilterState:
        """The predicted state, with (``vz_from_navdata``) its vertical velocity replaced by
        the navdata's measured one while that is finite: the filter's vz is a by-product of
        SLAM and altimeter heights that may disagree (a map's scale off by a few per cent), and
        it was measured at -2.9 m/s while the drone climbed at +0.5 m/s (gen-3001, after a
        scale recovery): the PID's derivative then commanded a full climb while hovering."""
        st = self.fusion.predicted(now_ns)
        n = self.nav.msg
        if not self.vz_from_navdata or n is None or not math.isfinite(n.vz_mps):
            return st
        x = np.array(st.x, dtype=float)
        x[S.VZ] = n.vz_mps
        return dataclasses.replace(st, x=x)

    def _brake(self, now_ns: int) -> bool:
        """(ours, issue 14) The drone moves over the ground faster than the mission ever flies
        it (navdata, a sensor: a gust, a pose jump the PID chases): hover -- the firmware's
        hover brakes with its whole tilt, the PID's damping with a quarter of it -- until
        the speed is below ``brake_release_mps``; then the PID takes the task on again.
        Normal flights on 22 Dec training recordings stayed under 0.55 m/s (17 runs)."""
        n = self.nav.msg
        if (self.brake_speed_mps is None or n is None or not self._flying()
                or not math.isfinite(n.vx_mps + n.vy_mps)):
            self.braking = False
            return False
        speed = math.hypot(n.vx_mps, n.vy_mps)
        if not self.braking and speed > self.brake_speed_mps:
            self.braking, self.brakes = True, self.brakes + 1
            self.bus.publish("/events", event(self.bus, SPEED_BRAKE, {
                "speed_mps": round(speed, 3)}))
        elif self.braking and speed < self.brake_release_mps:
            self.braking = False
        return self.braking

    def _too_low(self) -> bool:
        """The ultrasound (a sensor, not the estimate) says the hull is about to skim whatever
        is below (a desk top), while flying."""
        a = self.altimeter.msg
        return self._flying() and a is not None and np.isfinite(a.range_m) and a.range_m < (
            self.min_range_m)

    def _flying(self) -> bool:
        n = self.nav.msg
        return n is not None and n.state in (FlightState.FLYING, FlightState.HOVERING)

    def _too_high(self, now_ns: int) -> bool:
        """The altimeter's own height (its range plus the surface below, as the filter keeps
        it) is above ``max_height_m``, while flying: whatever the estimate says, no climb."""
        a = self.altimeter.msg
        if (self.max_height_m is None or a is None or not np.isfinite(a.range_m)
                or not self._flying()):
            return False
        surface = self.fusion.predicted(now_ns).ground_elevation_m
        return a.range_m + surface > self.max_height_m

    def hold(self, wp: Waypoint, now_ns: int, climb: float | None = None,
             hover_xy: bool = False) -> None:
        """Fly to ``wp`` with the PID; ``climb`` (ours) replaces its climb command (the scale
        recovery steers height on the altimeter alone, not on a filter it cannot trust).
        ``hover_xy`` (ours): x, y are held where they are on the navdata odometry alone (the
        optical-flow velocities integrated here), not on the fused map position -- for a map
        whose scale is not trusted: a rescale of such a map moves the fused position by
        metres at once, and a PID chasing that jump flew a drone into a wall at 2.5 m/s
        (gen-1011); the drone's own hover without a hold drifted into walls over a 40 s
        scale recovery (test grid on 588beca)."""
        self._raw = None
        t = self.pid.target
        if hover_xy and (not self._hover_xy or t is None or (t.x, t.y) != (wp.x, wp.y)):
            # hold here, on navdata odometry -- kept through a change of height or heading
            # only: the scale recovery's vertical moves re-anchored it at each move, and a
            # drone held that way slid 0.3 m over five moves into a wall (gen-14, training,
            # wind_drift on 9112853)
            self._anchor = self._odom.copy()
        self._climb, self._hover_xy = climb, hover_xy
        if self.pid.target != wp:
            self.pid.set_target(wp, now_ns)

    def hover(self) -> None:
        self._raw, self._climb, self._hover_xy = None, None, False
        self.pid.clear_target()

    def send(self, cmd: CmdVel) -> None:
        self._raw, self._climb, self._hover_xy = cmd, None, False

    def tick(self, now_ns: int) -> CmdVel:
        braking = self._brake(now_ns)
        if not self.live.check(now_ns).ok:
            self.stale_hovers += 1
            cmd = CmdVel()  # stale input: AR.Drone hover
        elif self._raw is not None:
            cmd = self._compensated(self._raw)
        else:
            # braking: the integral holds (the PID's error while the firmware brakes is not
            # the PID's to wind up)
            cmd = self.pid.update(self._pid_state(now_ns), now_ns, integrate=not braking)
            if self._climb is not None and self.pid.target is not None:
                cmd = CmdVel(cmd.linear_x, cmd.linear_y, self._climb, cmd.angular_z)
            if self._hover_xy and self.pid.target is not None:
                fwd, left = self._odometry_hold()
                cmd = CmdVel(fwd, left, cmd.linear_z, cmd.angular_z)
            cmd = self._compensated(cmd)
        if braking:
            cmd = CmdVel()  # AR.Drone hover: the firmware brakes on its optical flow
        if self._too_low() and cmd.linear_z < 0.3:
            self.low_climbs += 1
            cmd = CmdVel(cmd.linear_x, cmd.linear_y, 0.3, cmd.angular_z)
        elif self._too_high(now_ns) and cmd.linear_z > -0.2:
            self.high_descents += 1
            cmd = CmdVel(cmd.linear_x, cmd.linear_y, -0.2, cmd.angular_z)
        self.bus.publish("/cmd_vel", cmd)
        return cmd


class ExplorationNode:
    """The exploration manager (thesis §5.2-5.3) on the bus: answers DRONE_HOVERING with a
    SENDING_ACTION (or a ``nothing_to_explore`` event), marks DRONE_AVOIDING poses."""

    def __init__(self, bus: Bus, planner: Planner, view_period_ns: int,
                 blank_view: BlankViewConfig | None = None) -> None:
        self.bus, self.planner, self.period = bus, planner, view_period_ns
        self.pose: Latest = bus.subscribe_latest("/ekf/pose")
        self.status: Latest = bus.subscribe_latest("/slam/status")
        self.alt: Latest = bus.subscribe_latest("/drone/altimeter")
        self.active, self._view_ns, self._seq = False, -(10**18), 0
        self.decisions: list[tuple[int, dict]] = []
        # points of SLAM maps lost to a reset (map frame): still obstacles, kept beside the
        # current map's cloud (views go on from the EKF pose, dead-reckoned until the new map
        # is aligned: blocking them left the grid frozen for a 93 s alignment, airlab seed 4)
        self.archive = np.zeros((0, 3))
        self._cloud = np.zeros((0, 3))
        self.origin: Latest = bus.subscribe_latest("/slam/view_origin")
        self.blank_view = blank_view or BlankViewConfig()
        self.conflicts = 0
        self._views_on_map = 0  # trusted views integrated since the last SLAM map reset
        bus.subscribe("/perception/blank_view", self._on_blank)
        bus.subscribe("/slam/points", self._on_cloud)
        bus.subscribe("/slam/view_points", self._on_seen)
        bus.subscribe("/perception/floor_points", self._on_floor)
        bus.subscribe("/ekf/pose", self._on_pose)
        bus.subscribe("/planner/strategy", self._on_strategy)
        bus.subscribe("/events", self._on_event)

    def _tracking(self) -> bool:
        s: SlamReport | None = self.status.msg
        return s is not None and s.good

    def _on_cloud(self, c: PointCloud) -> None:
        self._cloud = np.asarray(c.points, dtype=float).reshape(-1, 3)
        pts = np.vstack([self.archive, self._cloud]) if len(self.archive) else self._cloud
        self.planner.update(cloud=pts)

    def _on_pose(self, p: PoseStamped) -> None:
        """``rays_to: map`` (the older way): the fused pose's view and visited square."""
        t = p.header.stamp_ns
        if (self.planner.config.raycast.rays_to is RayEnds.MAP and self.active
                and self._tracking() and t - self._view_ns >= self.period):
            self._view_ns = t
            self.planner.update(pose=p)

    def _on_seen(self, c: PointCloud) -> None:
        """One frame's camera and measured points (issue 11): the free-space rays, the close
        looks and the visited square. The fusion node publishes them only from good tracking
        on a map with a trusted metric scale, from take-off on -- autoInit's climb and descent
        see the floor just ahead of the take-off point, which a level camera cannot."""
        o: PoseStamped | None = self.origin.msg
        if (self.planner.config.raycast.rays_to is not RayEnds.SEEN or o is None
                or o.header.stamp_ns != c.header.stamp_ns):
            return
        view = camera_view_pose(o)
        self._views_on_map += 1
        self.planner.update(pose=view, seen=c)
        self.planner.update(pose=view)  # visited: where the camera was
        self._floor_below(view)

    def _on_floor(self, c: PointCloud) -> None:
        """Floor points of the floor-plane test: lines of sight down to the floor, integrated
        like measured points (the view's looks and visited square are already counted)."""
        o: PoseStamped | None = self.origin.msg
        if (o is None or o.header.stamp_ns != c.header.stamp_ns or len(c.points) == 0
                or self.planner.config.raycast.rays_to is not RayEnds.SEEN):
            return
        self.planner.update(pose=camera_view_pose(o), seen=c, looks=False)

    def _floor_below(self, view: DronePose) -> None:
        """(ours, issue 11) The ultrasound sees the floor straight below (its range equals the
        height over the take-off floor): nothing stands in the cells under the drone."""
        a = self.alt.msg
        if a is None or not np.isfinite(a.range_m) or abs(a.range_m - view.z) > 0.1:
            return
        self.planner.prove_floor(view.x, view.y, 0.15)

    def _on_blank(self, e: Event) -> None:
        """Safety never trusts the map (issue 11): the camera sees no floor texture low ahead
        -- a plain surface within ~2.3 m -- while the map says the way ahead is free further
        than that. The map is wrong there: its free cells ahead are withdrawn, and the
        communication node stops the task in flight (``blank_view_conflict``)."""
        c, o = self.blank_view, self.origin.msg
        if e.detail["blank_fraction"] < c.blank_fraction_stop or o is None:
            return
        view = camera_view_pose(o)
        run = self.planner.free_run_m(view, c.check_range_m)
        if run < c.conflict_free_m:
            return
        self.conflicts += 1
        self.planner.withdraw_ahead(view, c.withdraw_from_m, c.check_range_m, c.withdraw_half_deg)
        self.bus.publish("/events", event(self.bus, BLANK_VIEW_CONFLICT, {
            "blank_fraction": e.detail["blank_fraction"], "free_run_m": round(run, 2)}))

    def _on_event(self, e: Event) -> None:
        if e.name == FusionEvent.MAP_RESET:
            self.archive = np.vstack([self.archive, self._cloud])
            self._cloud = np.zeros((0, 3))
            self._views_on_map = 0
        elif e.name == FusionEvent.RESCALE and self._views_on_map > 0:
            # §5.2.4 moves the free layer with the map's new scale -- only when this map put
            # views into it: a map not yet trusted proved nothing, and rescaling the other
            # maps' free cells by its ratio (1.73 in one jump, gen-3) spreads them past walls
            self.planner.rescale(tuple(e.detail["fixed_point"]), float(e.detail["ratio"]))
        elif e.name == TASK_FAILED:
            self.planner.tracking_lost(float(e.detail["x"]), float(e.detail["y"]))
        elif e.name == LOOK_FAILED:
            self.planner.mark_looked(float(e.detail["x"]), float(e.detail["y"]),
                                     float(e.detail["yaw"]))

    def publish_map(self, header: Header | None = None) -> OccupancyGrid:
        """The occupancy and visited grids on the bus (the occupancy grid returned): after
        each decision, at each coverage sample and once at landing, so that a recording
        scores without the process (``monoexplore score``)."""
        h = header or now_header(self.bus)
        grid = self.planner.occupancy_msg(h)
        self.bus.publish("/map/occupancy", grid)
        self.bus.publish("/map/visited", self.planner.visited_msg(h))
        return grid

    def _on_strategy(self, s: Strategy) -> None:
        if s.drone_state is DroneState.DRONE_AVOIDING:
            self.planner.tracking_lost(s.x, s.y)
        if s.drone_state is not DroneState.DRONE_HOVERING:
            return
        self.active = True
        if self.pose.msg is None:  # no fused pose: nothing safe to decide
            self.bus.publish("/events", event(self.bus, NOTHING_TO_EXPLORE,
                                              {"request_seq": s.header.seq, "no_pose": True}))
            return
        pose = DronePose.from_pose_stamped(self.pose.msg)
        a = self.alt.msg
        alt = float(a.range_m) if a is not None and np.isfinite(a.range_m) else None
        answer = self.planner.decide(pose, altitude_m=alt)
        d = self.planner.last_decision
        self.decisions.append((s.header.seq, decision_record(answer, d.kind.value)))
        h = Header(s.header.seq, self.bus.clock.now_ns(), "map")
        self.publish_map(h)
        if d.kind is DecisionKind.NONE:
            self.bus.publish("/events", event(self.bus, NOTHING_TO_EXPLORE, {
                "request_seq": s.header.seq,
                "proven_free_m2": round(self.planner.proven_free_m2(), 2)}))
        else:
            if len(d.path_xy) > 1:  # a planned path (nearest_frontier): fly it, not a line
                poses = tuple(PoseStamped(Header(i, h.stamp_ns, "map"), (float(x), float(y),
                              pose.z), (0.0, 0.0, 0.0, 1.0)) for i, (x, y) in enumerate(d.path_xy))
                self.bus.publish("/planner/path", Path(answer.header, poses))
            self.bus.publish("/planner/strategy", answer)


def camera_view_pose(p: PoseStamped) -> DronePose:
    """The camera's position and the heading of its optical axis (camera z) as a DronePose."""
    R = quat_to_matrix(p.orientation)
    x, y, z = p.position
    return DronePose(float(x), float(y), float(z), float(np.arctan2(R[1, 2], R[0, 2])),
                     stamp_ns=p.header.stamp_ns)


def decision_record(s: Strategy, kind: str) -> dict:
    """What replay compares: the decision kind and the target (float32-rounded like the MCAP)."""
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    return {"kind": kind, "x": f32(s.x), "y": f32(s.y), "degree": int(s.degree),
            "direction": str(s.direction.value), "rot": str(s.rot.value)}
