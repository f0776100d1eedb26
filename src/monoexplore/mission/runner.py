"""``explore(room, seed, out_dir, ...)``: the product's main job (issue 6). Wires the drone,
SLAM, fusion, control, communication and exploration nodes on one bus, steps the simulation
deterministically under its clock, records every logged topic to ``run.mcap``, lands (at the
end, on Ctrl-C / SIGTERM, on a lost drone), then -- and only then -- scores the run against the
truth (``mission/evaluation.py``) and writes ``report.json``, ``map.png``, ``coverage.png``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from monoexplore.bus import Bus, McapRecorder
from monoexplore.bus.profile import CpuProfile, activate
from monoexplore.control import PidController
from monoexplore.drone.faults import FaultKind
from monoexplore.drone.interface import Drone
from monoexplore.errors import ConfigError
from monoexplore.eval import Outcome, RunReport, write_report
from monoexplore.eval.report import atomic_write
from monoexplore.explore import Planner
from monoexplore.explore.config import StrategyKind
from monoexplore.fusion import StateEstimator
from monoexplore.messages import (
    CmdVel,
    DroneState,
    Event,
    FlightState,
    Header,
    Navdata,
    OccupancyGrid,
    PoseStamped,
    SlamReport,
    Strategy,
    TrackingQuality,
)
from monoexplore.mission.commands import CommandSource, OperatorCommand
from monoexplore.mission.communication import CommunicationNode
from monoexplore.mission.config import (
    MissionConfig,
    backend_fusion_config,
    disturbance_config,
    mission_config_yaml,
    resolve_camera_mount,
)
from monoexplore.mission.evaluation import RunRecord, TruthLog, evaluate_run
from monoexplore.mission.nodes import (
    FAULT,
    BlankViewNode,
    ControlNode,
    DroneNode,
    ExplorationNode,
    FloorViewNode,
    FusionNode,
    NavdataSpikeGuard,
    SlamNode,
)
from monoexplore.mission.state_machine import LandingReason, MissionState
from monoexplore.mission.topics import mission_registry
from monoexplore.slam import Slam

_MS = 1_000_000


class Mission:
    """The nodes on one bus around one drone; ``tick()`` advances one control period."""

    def __init__(self, drone: Drone, config: MissionConfig, auto_start: bool = True,
                 fault_hooks: object | None = None, capabilities: object | None = None) -> None:
        # (issue 15) the camera-to-body extrinsics the backend declares, unless the run
        # config gives measured ones
        config = resolve_camera_mount(config, capabilities)
        m = config.mission
        self.config, self.drone = config, drone
        # the sensor topics' rates and staleness from what the backend declares
        self.bus = Bus(drone.clock, mission_registry(capabilities))
        self.profile = CpuProfile()  # CPU per stage (issue 13): report.stage_cpu_ms_per_s
        self.bus.use_profile(self.profile)
        self._profiling = False
        self.slam = Slam(drone.camera, config.slam, inline_mapper=config.inline_mapper)
        self.drone_node = DroneNode(self.bus, drone, config.faults, fault_hooks,
                                    NavdataSpikeGuard(m.navdata_spike_mps, m.navdata_spike_hold))
        self.blank_view = BlankViewNode(self.bus, config.blank_view)
        # (issue 15) on a wall clock (a hardware backend) the loop never waits for the
        # mapper: the wait is the lockstep simulator's, whose clock stops while it waits; on
        # hardware it stopped the whole loop -- control, navdata, staleness -- for 2.6 s
        # after a map reset, and the mission landed on "navdata stale" (Tello emulator)
        lockstep = getattr(capabilities, "simulated", True)
        # ... and the SLAM tracks in a thread of its own, its output published at each tick
        self.slam_node = SlamNode(self.bus, self.slam, m.cloud_period_ms * _MS,
                                  m.max_mapping_lag_ms * _MS if lockstep else None,
                                  m.view_period_ms * _MS, threaded=not lockstep)
        fusion_cfg = config.fusion
        if not lockstep and config.fusion_from_backend:
            fusion_cfg = backend_fusion_config(config.fusion, capabilities)
        est = StateEstimator(fusion_cfg)
        self.fusion = FusionNode(self.bus, est, m.ekf_pose_period_ms * _MS,
                                 config.scale_recovery.max_relative_std)
        self.planner = Planner(config.explore)
        self.floor_view = FloorViewNode(self.bus, drone.camera, config.floor_view)
        self.exploration = ExplorationNode(self.bus, self.planner, m.view_period_ms * _MS,
                                           config.blank_view)
        self.control = ControlNode(self.bus, self.fusion, PidController(config.control.pid),
                                   m.min_range_m, m.max_height_m, m.vz_from_navdata,
                                   m.brake_speed_mps, m.brake_release_mps,
                                   disturbance_config(config.control.disturbance, capabilities))
        self.comm = CommunicationNode(self.bus, self.fusion, self.control, config, auto_start)
        self.targets: list[tuple[float, float]] = []
        self.slam_cams: list[tuple[int, np.ndarray, int]] = []
        self.grids: list[tuple[float, OccupancyGrid]] = []
        self.bus.subscribe("/planner/strategy", self._on_strategy)
        self.bus.subscribe("/events", self._on_fault)
        self.bus.subscribe("/slam/status", self._on_status)
        self._pose = self.bus.subscribe_latest("/slam/pose")

    def _on_strategy(self, s: Strategy) -> None:
        if s.drone_state is DroneState.SENDING_ACTION:
            self.targets.append((s.x, s.y))

    def _on_fault(self, e: Event) -> None:
        """(issue 14) the kill_ba_worker fault: its start kills the SLAM's own worker (the
        drone wrapper cannot reach it); the SLAM goes on as it would after a crash."""
        if (e.name == FAULT and e.detail.get("started")
                and e.detail.get("fault") == FaultKind.KILL_BA_WORKER.value):
            self.slam.kill_ba_worker()

    def _on_status(self, s: SlamReport) -> None:  # for the scale evaluation: GOOD SLAM poses
        p: PoseStamped | None = self._pose.msg
        if s.quality is TrackingQuality.GOOD and p is not None and p.header.stamp_ns == (
                s.header.stamp_ns):
            self.slam_cams.append((p.header.stamp_ns, np.array(p.position), s.map_id))

    @property
    def now_ns(self) -> int:
        return self.drone.clock.now_ns()

    def tick(self) -> MissionState:
        p = self.profile
        if not self._profiling:  # the thread that ticks: its image copies count too
            activate(p)
            self._profiling = True
        with p.stage("physics_sensors"):  # minus the callbacks its publishes run
            self.drone_node.step(self.config.mission.control_period_ms * _MS)
        self.slam_node.drain()  # (wall clock) the tracker thread's output; lockstep: nothing
        now = self.now_ns
        with p.stage("fusion"):
            self.fusion.tick(now)
        with p.stage("mission"):
            state = self.comm.tick(now)
        with p.stage("control"):
            self.control.tick(now)
        return state

    def stage_cpu_ms_per_s(self) -> dict[str, float]:
        """CPU ms per simulated second by stage so far, helper threads and worker processes
        included (call once, at the end of the flight, before :meth:`close`)."""
        self.profile.sample_threads_and_workers()
        return self.profile.per_sim_second(self.now_ns * 1e-9)

    def estimated_xyz(self) -> np.ndarray | None:
        st = self.fusion.current(self.now_ns)
        return None if st.mode.value == "uninitialised" else st.position.copy()

    def close(self) -> None:
        self.slam_node.close()
        self.slam.close()


class _Stop:
    """SIGINT / SIGTERM during a mission: land and finalise (a second signal interrupts)."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[_Stop]:
    stop = _Stop()
    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, stop)
    except ValueError:  # not the main thread: no handlers, Ctrl-C is the caller's business
        pass
    try:
        yield stop
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _progress(mission: Mission, wall0: float, end: str = "\r") -> None:
    comm = mission.comm
    occ = mission.planner.occupancy
    free_m2 = float(occ.known_free.sum()) * occ.geometry.resolution_m ** 2
    bat = comm.nav.msg.battery_pct if comm.nav.msg is not None else float("nan")
    t = comm.executive.flight_time_s(mission.now_ns)
    rtf = mission.now_ns * 1e-9 / max(time.perf_counter() - wall0, 1e-9)
    sys.stderr.write(f"[{t:6.1f} s] {comm.sm.state.value:26s} free {free_m2:5.1f} m2  "
                     f"losses {comm.executive.tracking_losses}"
                     f"  battery {bat:5.1f} %  x{rtf:.2f}   {end}")
    sys.stderr.flush()


_OUTCOMES = {LandingReason.COMPLETE: Outcome.COMPLETE, LandingReason.BATTERY: Outcome.BATTERY,
             LandingReason.TIME_LIMIT: Outcome.TIME_LIMIT, LandingReason.LOST: Outcome.LOST,
             LandingReason.ABORTED: Outcome.ABORTED}


def configure(config: MissionConfig | None, strategy: str, max_flight_time_s: float | None
              ) -> MissionConfig:
    cfg = config or MissionConfig()
    kind = StrategyKind(strategy)
    cfg = dataclasses.replace(cfg, explore=dataclasses.replace(cfg.explore, strategy=kind))
    if max_flight_time_s is not None:
        cfg = dataclasses.replace(cfg, mission=dataclasses.replace(
            cfg.mission, max_flight_time_s=float(max_flight_time_s)))
    return cfg


def fly(mission: Mission, stop: _Stop, truth: TruthLog, progress: bool, wall0: float,
        sim_limit_s: float = 1500.0) -> None:
    """Tick until LANDED (a stop request lands first); truth is only sampled, never used."""
    last_print, next_grid = 0.0, 0.0
    m = mission.config.mission
    while mission.comm.sm.state is not MissionState.LANDED:
        # the operator's LAND, from the CLI
        if stop.requested and not mission.comm.executive.user_land:
            mission.comm.request(OperatorCommand.LAND, CommandSource.CLI)
        mission.tick()
        with mission.profile.stage("evaluation"):
            truth.sample(mission.now_ns, mission.estimated_xyz(), mission.comm.sm.state.value)
        t = mission.comm.executive.flight_time_s(mission.now_ns)
        if mission.comm.executive.takeoff_ns is not None and t >= next_grid:
            next_grid += m.coverage_sample_s
            h = Header(0, mission.now_ns, "map")
            with mission.profile.stage("evaluation"):  # recorded too: `score` reads them
                mission.grids.append((t, mission.exploration.publish_map(h)))
        if progress and time.perf_counter() - last_print > 0.5:
            last_print = time.perf_counter()
            _progress(mission, wall0)
        if mission.now_ns * 1e-9 > sim_limit_s:
            mission.comm.executive.user_land = True
    if progress:
        _progress(mission, wall0, end="\n")
        sn = mission.slam_node
        sys.stderr.write(f"SLAM: {len(sn.track_ms)} frames tracked; the loop waited for the "
                         f"mapper {sn.mapper_waits} times ({sn.mapper_wait_s:.1f} s wall)\n")


def explore(room: object, seed: int, out_dir: str | Path, strategy: str = "dynamic",
            max_flight_time_s: float | None = None, progress: bool = True,
            config: MissionConfig | None = None, drone: str = "sim",
            started_s: float | None = None,
            backend_options: Mapping[str, Any] | None = None) -> RunReport:
    """Fly one mission and write report.json, map.png, coverage.png and run.mcap in out_dir.

    ``room``: a built-in name, a YAML path or a ``Room`` (a malformed file raises ``RoomError``
    naming the field, before take-off). On SIGINT/SIGTERM the drone lands and the report says
    ``aborted``; the function then raises ``KeyboardInterrupt`` (after every file is written).
    The run is scored after the simulator is closed, so ``peak_rss_mb`` includes its workers.
    ``drone``: the backend (``monoexplore.backends``); the mission gets only its ``Drone``,
    the evaluation its ground truth. ``started_s`` (``time.perf_counter()``; default: now) is
    when the command started: ``wall_time_s`` / ``realtime_factor`` count from it to the
    report written (start-up and scoring included); ``flight_realtime_factor`` is the flight
    loop's alone. ``backend_options``: the backend's (a hardware drone's ports, camera).

    A hardware ``drone`` has no ground truth: ``room`` (or None) is then only the floor plan
    its map is scored against after landing (``scoring`` ``floor_plan``; ``none`` without a
    room), the drone having taken off at the room's start; it never reaches the mission.
    """
    t_start = time.perf_counter() if started_s is None else float(started_s)
    from monoexplore.backends import open_backend, parse_drone_spec
    from monoexplore.mission.evaluation import peak_rss_mb
    from monoexplore.world import load_room
    from monoexplore.world.room import Room

    cfg = configure(config, strategy, max_flight_time_s)
    room_obj = (room if isinstance(room, Room) or room is None else load_room(room))
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"run folder {out}: cannot create it ({exc.strerror or exc})") from None
    # sim: frames rendered in a worker process, pipelined with the loop (same images)
    if room_obj is None and parse_drone_spec(drone)[0] == "sim":
        raise ConfigError("the simulator needs a room (--room)")
    room_name = room_obj.name if room_obj is not None else "unknown"
    backend = open_backend(drone, room_obj, seed, render_worker=True,
                           **dict(backend_options or {}))
    try:
        mission = Mission(backend.drone, cfg, fault_hooks=backend.fault_hooks,
                          capabilities=backend.capabilities)
    except BaseException:  # nothing flew: free the backend (its render worker) and say why
        backend.close()
        raise
    if backend.truth is not None:
        truth = TruthLog(backend.truth)
    else:  # hardware: no truth while flying; the room file (if any) only for the score
        start = room_obj.start if room_obj is not None else None
        truth = TruthLog(None, start.position if start else (0.0, 0.0), start.yaw if start else 0.0)
    wall0 = time.perf_counter()
    wall, failure = 0.0, None
    record: RunRecord | None = None
    error: BaseException | None = None
    stage_cpu: dict[str, float] | None = None
    config_yaml = mission_config_yaml(mission.config)  # the camera mount as flown
    atomic_write(out / "config.yaml", config_yaml)  # what replay and a re-run use
    meta = {"room": room_name, "seed": str(seed), "strategy": strategy,
            "config_yaml": config_yaml}
    unix0 = getattr(backend.drone.clock, "unix_at_zero_s", None)
    if unix0 is not None:  # a wall clock: `monoexplore score --truth LOG` aligns on it
        meta["clock_unix_at_zero_s"] = f"{unix0:.6f}"

    def score(run: RunRecord) -> RunReport:
        run = dataclasses.replace(run, peak_rss_mb=peak_rss_mb())
        report = evaluate_run(room_obj, truth, run, out)
        total_s = time.perf_counter() - t_start  # the whole command, figures drawn
        report = dataclasses.replace(
            report, wall_time_s=total_s, flight_realtime_factor=report.realtime_factor,
            realtime_factor=report.flight_time_s / total_s if total_s > 0 else None)
        write_report(report, out / "report.json")
        return report

    try:
        with _stop_on_signals() as stop, McapRecorder(out / "run.mcap", mission.bus, cfg.recorder,
                                                      metadata=meta) as rec:
            info = yaml.safe_dump(backend.drone.camera.to_camera_info(), sort_keys=False)
            rec.add_attachment("camera_info.yaml", info.encode(), "application/yaml", 0)
            try:
                fly(mission, stop, truth, progress, wall0)
                mission.exploration.publish_map()  # the map at landing, in the recording
                with contextlib.suppress(Exception):  # a measurement: never fails the run
                    stage_cpu = mission.stage_cpu_ms_per_s()  # recorder thread still alive
            except Exception:
                failure = _emergency_landing(mission)  # a bug must not leave it flying
                raise
            finally:
                wall = time.perf_counter() - wall0
                if failure is None and mission.comm.sm.state is not MissionState.LANDED:
                    failure = _emergency_landing(mission)
        record = _record(mission, room_name, seed, strategy, wall)
        record = dataclasses.replace(record, stage_cpu_ms_per_s=stage_cpu, faults=tuple(
            f.describe() for f in cfg.faults.scheduled()), workers=_workers(mission, backend))
    except BaseException as exc:
        error = exc
        if failure is not None:  # still leave a report (outcome aborted) behind
            with contextlib.suppress(Exception):
                record = _record(mission, room_name, seed, strategy, wall)
    finally:
        mission.close()
        backend.close()
    if error is not None:
        if record is not None:
            with contextlib.suppress(Exception):
                score(record)
        raise error
    assert record is not None
    report = score(record)
    if stop.requested:
        raise KeyboardInterrupt
    return report


def _workers(mission: Mission, backend: object) -> tuple[dict[str, object], ...]:
    """The worker processes' fates for the report: the SLAM's and the drone's (if any)."""
    drone_status = getattr(getattr(backend, "fault_hooks", None), "worker_status", None)
    return tuple(mission.slam.worker_status()
                 + (drone_status() if callable(drone_status) else []))


def _emergency_landing(mission: Mission, timeout_s: float = 20.0) -> str:
    """The loop failed (an exception or a signal): land the drone directly, no autonomy.
    Touchdown is judged from the drone's own navdata flight state, as on a real drone (never
    the simulator's truth)."""
    mission.comm.sm.reason = mission.comm.sm.reason or LandingReason.ABORTED
    with contextlib.suppress(Exception):
        mission.drone.send(CmdVel())
        mission.drone.land()
        for _ in range(int(timeout_s / 0.1)):
            states = [m.state for m in mission.drone.spin(100 * _MS) if isinstance(m, Navdata)]
            if states and states[-1] in (FlightState.LANDED, FlightState.CRASHED,
                                         FlightState.EMERGENCY):
                break
    mission.comm.executive.touchdown_ns = mission.comm.executive.touchdown_ns or mission.now_ns
    return "emergency landing"


def _record(mission: Mission, room_name: str, seed: int, strategy: str, wall_s: float
            ) -> RunRecord:
    comm, planner = mission.comm, mission.planner
    reason = comm.sm.reason or LandingReason.ABORTED
    snap = mission.slam.map_snapshot()
    st = mission.fusion.current(mission.now_ns)
    return RunRecord(
        room_name=room_name, seed=seed, strategy=strategy,
        outcome=_OUTCOMES[reason],
        flight_time_s=comm.executive.flight_time_s(mission.now_ns), wall_time_s=wall_s,
        grids=mission.grids, final_grid=planner.occupancy_msg(Header(0, mission.now_ns, "map")),
        visited_mask=planner.visited.visited.copy(), targets_xy=np.array(mission.targets),
        est_scale=st.scale, slam_cams=mission.slam_cams,
        tracking_losses=comm.executive.tracking_losses,
        recoveries=comm.executive.recoveries, slam_track_ms=mission.slam_node.track_ms,
        planner_ms=list(planner.decision_ms), keyframes=snap.n_keyframes,
        map_points=snap.n_points, takeoff_ns=comm.executive.takeoff_ns,
        # None (a crash in the loop): the report uses the outcome
        stop_reason=comm.executive.stop_reason,
        unscaled_flight_s=float(comm.executive.unscaled_flight_s))
