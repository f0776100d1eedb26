"""``monoexplore bench control``: the closed-loop figures, flown by the mission itself.

The product's own loop (:class:`~monoexplore.mission.runner.Mission`: SLAM, EKF, PID,
autoInit, the mission's state machine and task executor) flies a script of operator
commands and one scripted path, as the station would fly it (issue 12: the benchmark used to
run SLAM -> EKF -> PID -> autoInit in a harness of its own, which ignored one autoInit action
and had no mission in it):

1. ``TAKEOFF``: the mission's autoInit; then READY, the mission's own position hold, for
   ``hold_s`` (20 s) -> ``hold_rmse_m`` (true position against the held point);
2. ``START`` with the ``square`` strategy: tum_ardrone's 1 m x 1 m square from the start,
   twice, as the mission's tasks (waypoint steps, target-reached rule) ->
   ``square_rmse_m`` (true position against the segment being flown) and corners reached;
3. the mission hovering after the square, ``blind_s`` (3 s) of camera covered (the bench
   withholds the images at the ``Drone`` interface: the mission sees what a covered lens
   gives) -> ``deadreckon_drift_m`` (growth of the EKF's position error while blind), and
   the mission's own answer to it (its tracking-loss chain) in ``events``;
4. after ``settle_s``: ``scale_error`` (filter scale against the Sim(3) of the SLAM's GOOD
   camera positions onto the truth), ``ekf_nees_*`` over the flight, then ``LAND``.

Truth is read by this module only, to score (the mission gets the ``Drone`` alone).
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from monoexplore.eval.metrics import scale_error
from monoexplore.explore.config import StrategyKind
from monoexplore.fusion.config import DelayConfig, MotionModelParams
from monoexplore.fusion.types import PUBLIC_DIM, S
from monoexplore.geometry.transforms import rot_z
from monoexplore.messages import Event, Image
from monoexplore.mission.commands import CommandSource, OperatorCommand, OperatorPhase
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.evaluation import TruthLog
from monoexplore.mission.state_machine import MissionEvent, MissionState, MissionTransition


@dataclass(frozen=True)
class ControlScript:
    """The benchmark's script (seconds of simulated flight)."""

    init_timeout_s: float = 120.0
    hold_s: float = 20.0
    hold_skip_s: float = 2.0  # the hold's first seconds (settling after autoInit) not scored
    square_timeout_s: float = 180.0
    pre_blind_s: float = 5.0
    blind_s: float = 3.0
    settle_s: float = 3.0
    land_timeout_s: float = 30.0


class Blindfold:
    """The drone as the mission sees it, with the lens coverable: while ``covered`` its
    images are withheld (everything else passes). Any ``Drone`` (attribute access passes
    through), so the mission is handed a drone, not the simulator."""

    def __init__(self, drone: Any) -> None:
        self._drone = drone
        self.covered = False

    def spin(self, duration_ns: int) -> Iterator[object]:
        for m in self._drone.spin(duration_ns):
            if not (self.covered and isinstance(m, Image)):
                yield m

    def __getattr__(self, name: str) -> Any:
        return getattr(self._drone, name)


def seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


class _Scorer:
    """Truth, sampled each tick (the runner's :class:`TruthLog`: the mission's map frame is
    the take-off point and heading), and the filter's NEES against it: the evaluation's
    side only."""

    def __init__(self, probe: Any) -> None:
        self.probe = probe
        self.log = TruthLog(probe)
        self.nees: list[tuple[int, float, str]] = []

    def position(self) -> np.ndarray:
        return np.array(self.log.to_map(self.probe.position))

    def sample(self, now_ns: int, st: Any, state: str) -> None:
        tr = self.probe
        flying = st is not None and st.mode.value != "uninitialised"
        self.log.sample(now_ns, st.position.copy() if flying else None, state)
        if not flying:
            return
        yaw0 = self.log.takeoff_yaw
        x = np.zeros(PUBLIC_DIM)
        x[0:3] = self.position()
        x[3:6] = rot_z(-yaw0) @ np.asarray(tr.velocity, float)
        rpy = tr.rpy
        x[S.ROLL], x[S.PITCH], x[S.YAW] = rpy[0], rpy[1], rpy[2] - yaw0
        x[S.YAW_RATE] = tr.yaw_rate
        e = st.x - x
        e[S.YAW] = math.remainder(e[S.YAW], 2 * math.pi)
        with np.errstate(all="ignore"), contextlib.suppress(np.linalg.LinAlgError):
            self.nees.append((now_ns, float(e @ np.linalg.solve(st.P, e)), st.mode.value))


def bench_control(
    room: str = "airlab", seed: int = 1, tum_defaults: bool = False, json_path: str | None = None,
    config: MissionConfig | None = None, script: ControlScript | None = None,
    progress: bool = False,
) -> dict:
    """Run the benchmark and return (and, with ``json_path``, write) its figures. ``config``
    (``--config FILE`` over the mission defaults) flies it, as it flies a mission."""
    out = _bench_control(room, seed, tum_defaults, config or MissionConfig(),
                         script or ControlScript(), progress)
    if json_path:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=1)
    return out


def _bench_config(cfg: MissionConfig, tum_defaults: bool) -> MissionConfig:
    """The mission's config with the script's path: the ``square`` strategy, no time limit
    (the script lands), and no landing on "nothing to explore" after the square (the script
    hovers on for the blind seconds)."""
    fusion = cfg.fusion  # by default the constants identified from recorded sim flights
    if tum_defaults:  # tum_ardrone's constants and 100 ms control delay
        fusion = replace(fusion, motion=MotionModelParams(), delay=DelayConfig())
    return replace(cfg, fusion=fusion,
                   explore=replace(cfg.explore, strategy=StrategyKind.SQUARE),
                   mission=replace(cfg.mission, max_flight_time_s=None,
                                   nothing_retries=1_000_000))


def _bench_control(room: str, seed: int, tum_defaults: bool, cfg: MissionConfig,
                   script: ControlScript, progress: bool) -> dict:
    from monoexplore.backends import open_backend
    from monoexplore.mission.runner import Mission

    cfg = _bench_config(cfg, tum_defaults)
    backend = open_backend("sim", room, seed, render_worker=True)
    drone = Blindfold(backend.drone)
    truth = backend.truth
    try:
        mission = Mission(drone, cfg, auto_start=False, fault_hooks=backend.fault_hooks,
                          capabilities=backend.capabilities)
    except BaseException:
        backend.close()
        raise
    wall0 = time.perf_counter()
    try:
        return _fly_script(mission, drone, _Scorer(truth), script, room, seed, wall0, progress)
    finally:
        if mission.comm.sm.state is not MissionState.LANDED:
            with contextlib.suppress(Exception):
                _land(mission, None, script.land_timeout_s)
        mission.close()
        backend.close()


def _run_until(mission: Any, scorer: _Scorer | None, seconds: float,
               done: Callable[[], bool] = lambda: False) -> None:
    """Tick the mission (truth sampled) for ``seconds`` of simulated time, until ``done()``
    or until it has landed."""
    end = mission.now_ns + int(seconds * 1e9)
    while (mission.now_ns < end and mission.comm.sm.state is not MissionState.LANDED
           and not done()):
        _tick(mission, scorer)


def _land(mission: Any, scorer: _Scorer | None, timeout_s: float) -> bool:
    if not mission.comm.executive.user_land:
        mission.comm.request(OperatorCommand.LAND, CommandSource.CLI)
    _run_until(mission, scorer, timeout_s)
    return mission.comm.sm.state is MissionState.LANDED


def _tick(mission: Any, scorer: _Scorer | None) -> None:
    state = mission.tick()
    if scorer is not None:
        scorer.sample(mission.now_ns, mission.fusion.current(mission.now_ns), state.value)


def _fly_script(mission: Any, drone: Blindfold, scorer: _Scorer, script: ControlScript,
                room: str, seed: int, wall0: float, progress: bool) -> dict:
    comm = mission.comm
    events: list[Event] = []
    states: list[MissionTransition] = []
    mission.bus.subscribe("/events", events.append)
    mission.bus.subscribe("/mission/state",
                          lambda e: states.append(MissionTransition.from_event(e)))
    out: dict = {"room": room, "seed": seed, "loop": "mission",
                 "strategy": StrategyKind.SQUARE.value}

    def note(stage: str) -> None:
        if progress:
            print(f"bench control {room} seed {seed}: {stage} at "
                  f"{mission.now_ns * 1e-9:.1f} s (sim)", file=sys.stderr, flush=True)

    # 1. take-off and autoInit, then the mission's hold in READY
    comm.request(OperatorCommand.TAKEOFF, CommandSource.CLI)
    _run_until(mission, scorer, script.init_timeout_s,
               lambda: comm.phase is OperatorPhase.READY)
    ready = comm.phase is OperatorPhase.READY
    out["autoinit"] = "done" if ready else "failed"
    out["autoinit_s"] = round(mission.now_ns * 1e-9, 2)
    note(f"autoInit {out['autoinit']}")
    if not ready:
        return _finish(out, mission, scorer, events, states, script, wall0)
    home = mission.control.pid.target
    hold_err: list[float] = []
    t_skip = mission.now_ns + int(script.hold_skip_s * 1e9)
    end = mission.now_ns + int(script.hold_s * 1e9)
    while mission.now_ns < end and comm.phase is OperatorPhase.READY:
        _tick(mission, scorer)
        if mission.now_ns >= t_skip and home is not None:
            hold_err.append(float(np.linalg.norm(scorer.position() - home.position)))
    out["hold_rmse_m"] = float(np.sqrt(np.mean(np.square(hold_err)))) if hold_err else None
    out["hold_point"] = None if home is None else [round(float(v), 3) for v in home.position]

    # 2. START: the square, as the mission's tasks
    comm.request(OperatorCommand.START, CommandSource.CLI)
    n_corners = 4 * mission.config.explore.static.square_laps
    sq_err: list[float] = []
    last_goal = None if home is None else home.position.copy()
    seen_task, seg = None, None
    end = mission.now_ns + int(script.square_timeout_s * 1e9)
    while mission.now_ns < end and comm.sm.state is not MissionState.LANDED:
        _tick(mission, scorer)
        task = comm.executive.task
        if task is not None and task is not seen_task:  # a new task: its segment
            seen_task, g = task, task.goal
            goal = np.array([g.x, g.y, g.z])
            seg, last_goal = (goal if last_goal is None else last_goal, goal), goal
        if comm.sm.state is MissionState.MOVING and seg is not None:
            sq_err.append(seg_dist(scorer.position(), *seg))
        if (len(mission.targets) >= n_corners and comm.sm.state is MissionState.HOVERING
                and task is None):
            break
    reached = sum(1 for t in states if t.event is MissionEvent.TARGET_REACHED)
    out["square_rmse_m"] = float(np.sqrt(np.mean(np.square(sq_err)))) if sq_err else None
    out["square_corners_reached"] = f"{min(reached, n_corners)}/{n_corners}"
    out["square_tasks_sent"] = len(mission.targets)
    note(f"square: {out['square_corners_reached']} corners")

    # 3. hover, then the lens covered
    _run_until(mission, scorer, script.pre_blind_s)
    st = mission.fusion.current(mission.now_ns)
    e0 = st.position - scorer.position()
    drone.covered = True
    _run_until(mission, scorer, script.blind_s)
    drone.covered = False
    st = mission.fusion.current(mission.now_ns)
    e1 = st.position - scorer.position()
    out["deadreckon_drift_m"] = float(np.linalg.norm(e1 - e0))
    _run_until(mission, scorer, script.settle_s)
    return _finish(out, mission, scorer, events, states, script, wall0)


def _finish(out: dict, mission: Any, scorer: _Scorer, events: list[Event],
            states: list[MissionTransition], script: ControlScript, wall0: float) -> dict:
    st = mission.fusion.current(mission.now_ns)
    s_true = scorer.log.true_scale(mission.slam_cams)
    out["scale_error"] = scale_error(st.scale, s_true) if s_true else None
    nees = np.array([n for _, n, mode in scorer.nees if mode == "visual" and math.isfinite(n)])
    out["ekf_nees_mean"] = float(np.mean(nees)) if len(nees) else None
    out["ekf_nees_median"] = float(np.median(nees)) if len(nees) else None
    out["ate_rmse_m"] = scorer.log.ate()
    out["mission_states"] = [f"{t.old.value}>{t.new.value} ({t.event.value})"
                             for t in states]
    out["events"] = dict(Counter(e.name for e in events))
    out["landed"] = _land(mission, scorer, script.land_timeout_s)
    out["collisions"] = scorer.probe.collisions
    out["flight_time_s"] = round(mission.comm.executive.flight_time_s(mission.now_ns), 2)
    out["wall_time_s"] = round(time.perf_counter() - wall0, 2)
    track = mission.slam_node.track_ms
    out["slam_track_ms_p50"] = float(np.median(track)) if len(track) else None
    stages = mission.stage_cpu_ms_per_s()
    out["stage_cpu_ms_per_s"] = stages
    out["fusion_cpu_ms_per_s"] = stages.get("fusion")
    return out


__all__ = ["Blindfold", "ControlScript", "bench_control"]
