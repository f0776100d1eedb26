"""``monoexplore bench control``: closed loop with the real SLAM + EKF + PID and no ground truth
in the loop: autoInit, hold a point for 20 s, tum_ardrone's 1 m x 1 m square at two heights,
then 3 s of forced vision loss while hovering. Truth is read only to score the run."""

from __future__ import annotations

import json
import math
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field, replace

import numpy as np

from monoexplore.backends import open_backend
from monoexplore.control import (
    AutoInit,
    PidController,
    SlamStatus,
    StepStatus,
    TargetReachedRule,
    Waypoint,
)
from monoexplore.control.autoinit import HoldPosition, ResetSlam, SendCommand, Takeoff
from monoexplore.control.config import AutoInitConfig, TargetConfig
from monoexplore.eval.trajectory import umeyama
from monoexplore.fusion import SlamObservation, StateEstimator
from monoexplore.fusion.config import DelayConfig, MotionModelParams
from monoexplore.fusion.types import PUBLIC_DIM, S
from monoexplore.geometry.transforms import rot_z
from monoexplore.messages import Altimeter, CmdVel, Image, Navdata
from monoexplore.mission.config import MissionConfig
from monoexplore.slam import Slam, SlamState, TrackingQuality

TICK_NS = 20_000_000
SUB_NS = 5_000_000



@dataclass
class Run:
    drone: object
    slam: Slam
    est: StateEstimator
    probe: object = None  # the backend's ground truth (evaluation of the figures only)
    pid: PidController = field(default_factory=PidController)
    blind: bool = False
    last: object = None
    truth: list = field(default_factory=list)  # (t, pos, vel, rpy, yaw_rate, T_world_cam)
    cam: list = field(default_factory=list)  # (stamp, T_slam_cam, map_id) of GOOD frames
    timings: dict = field(default_factory=lambda: defaultdict(list))
    events: list = field(default_factory=list)
    nees: list = field(default_factory=list)
    p0: np.ndarray | None = None
    yaw0: float = 0.0

    @property
    def now(self) -> int:
        return self.drone.clock.now_ns()

    def to_map(self, p_world: np.ndarray) -> np.ndarray:
        return rot_z(-self.yaw0) @ (p_world - self.p0)

    def status(self) -> SlamStatus:
        r = self.last
        if r is None or r.state is SlamState.INITIALISING:
            return SlamStatus.INITIALISING
        if r.state is SlamState.TRACKING and r.quality is TrackingQuality.GOOD:
            return SlamStatus.TRACKING
        return SlamStatus.LOST

    def _timed(self, key: str, f, *a):
        t0 = time.perf_counter()
        out = f(*a)
        self.timings[key].append((time.perf_counter() - t0) * 1e3)
        return out

    def tick(self, cmd: CmdVel) -> None:
        self.drone.send(cmd)
        self.est.on_cmd(cmd, self.now)
        for _ in range(TICK_NS // SUB_NS):
            for m in self.drone.spin(SUB_NS):
                self._message(m)
            tr = self.probe
            self.truth.append((self.now, tr.position, tr.velocity, tr.rpy, tr.yaw_rate,
                               tr.T_world_cam))

    def _message(self, m) -> None:
        if isinstance(m, Navdata):
            self.events += self._timed("navdata", self.est.on_navdata, m)
        elif isinstance(m, Altimeter):
            self.events += self._timed("altimeter", self.est.on_altimeter, m)
        elif isinstance(m, Image):
            t0 = time.perf_counter()
            r = self.slam.process(m)
            self.timings["slam"].append((time.perf_counter() - t0) * 1e3)
            self.last = r
            q = "lost" if self.blind else r.quality.value
            obs = SlamObservation.from_track(r.stamp_ns, r.T_world_cam, q, r.map_id)
            if r.quality is TrackingQuality.GOOD and r.T_world_cam is not None:
                self.cam.append((r.stamp_ns, r.T_world_cam.copy(), r.map_id))
            self.events += self._timed("slam_fusion", self.est.on_slam, obs)

    def state(self):
        st = self._timed("predict", self.est.predicted_state, self.now)
        if self.p0 is not None and st.mode.value != "uninitialised":
            self._nees(st)
        return st

    def _nees(self, st) -> None:
        _, p, v, rpy, yr, _ = self.truth[-1]
        x = np.zeros(PUBLIC_DIM)
        x[0:3] = self.to_map(p)
        x[3:6] = rot_z(-self.yaw0) @ v
        x[S.ROLL], x[S.PITCH], x[S.YAW] = rpy[0], rpy[1], rpy[2] - self.yaw0
        x[S.YAW_RATE] = yr
        e = st.x - x
        e[S.YAW] = math.remainder(e[S.YAW], 2 * math.pi)
        self.nees.append((self.now, float(e @ np.linalg.solve(st.P, e)), st.mode.value))

    def command(self, wp: Waypoint) -> CmdVel:
        if self.pid.target != wp:
            self.pid.set_target(wp, self.now)
        return self.pid.update(self.state(), self.now)


def autoinit(run: Run, max_s: float = 90.0, cfg: AutoInitConfig | None = None) -> StepStatus:
    step = AutoInit(cfg)
    for _ in range(int(max_s * 1e9 / TICK_NS)):
        out = step.update(run.now, run.state(), run.status())
        cmd = CmdVel()
        for a in out.actions:
            if isinstance(a, Takeoff):
                run.drone.takeoff()
            elif isinstance(a, ResetSlam):
                run.slam.reset()
            elif isinstance(a, SendCommand):
                cmd = a.cmd
            elif isinstance(a, HoldPosition):
                cmd = run.command(a.target)
        if out.status is not StepStatus.RUNNING:
            return out.status
        run.tick(cmd)
    return StepStatus.FAILED


def hold(run: Run, wp: Waypoint, seconds: float, rule=None):
    track = []
    if rule is not None:
        rule.reset(wp)
    for _ in range(int(seconds * 1e9 / TICK_NS)):
        cmd = run.command(wp)
        if rule is not None and rule.update(run.est.current_state(run.now), run.now):
            break
        run.tick(cmd)
        track.append((run.now, run.to_map(run.truth[-1][1])))
    return track


def seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def true_scale(run: Run) -> float:
    """Metres per SLAM unit of the final map: Sim(3) of SLAM camera positions onto the truth."""
    final = run.cam[-1][2]
    cams = [(t, T) for t, T, mid in run.cam if mid == final]
    tt = np.array([r[0] for r in run.truth])
    P_true = np.array([r[5][:3, 3] for r in run.truth])
    idx = np.clip(np.searchsorted(tt, [t for t, _ in cams]), 0, len(tt) - 1)
    return umeyama(np.array([T[:3, 3] for _, T in cams]), P_true[idx]).scale


def bench_control(
    room: str = "airlab", seed: int = 1, tum_defaults: bool = False, json_path: str | None = None,
    config: MissionConfig | None = None,
) -> dict:
    """Run the benchmark and return (and, with ``json_path``, write) its figures. ``config``
    (``--config FILE`` over the mission defaults): its ``slam``, ``fusion``, ``control.pid``
    and ``control.autoinit`` fly the benchmark, as they fly a mission."""
    out = _bench_control(room, seed, tum_defaults, config or MissionConfig())
    if json_path:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=1)
    return out


def _bench_control(room: str, seed: int, tum_defaults: bool, cfg: MissionConfig) -> dict:
    backend = open_backend("sim", room, seed)
    drone, truth = backend.drone, backend.truth
    fusion = cfg.fusion  # by default the constants identified from recorded sim flights
    if tum_defaults:  # tum_ardrone's constants and 100 ms control delay
        fusion = replace(fusion, motion=MotionModelParams(), delay=DelayConfig())
    run = Run(drone, Slam(drone.camera, cfg.slam), StateEstimator(fusion),
              pid=PidController(cfg.control.pid), probe=truth)
    run.p0 = truth.position.copy()
    run.p0[2] = 0.0
    run.yaw0 = truth.yaw
    wall0 = time.perf_counter()
    status = autoinit(run, cfg=cfg.control.autoinit)
    out: dict = {"room": room, "seed": seed, "autoinit": status.value}
    if status is not StepStatus.DONE:
        return out | {"collisions": truth.collisions}
    st = run.est.current_state(run.now)
    home = Waypoint(*st.position, st.yaw)
    track = hold(run, home, 20.0)
    err = [np.linalg.norm(p - home.position) for t, p in track[100:]]
    out["hold_rmse_m"] = float(np.sqrt(np.mean(np.square(err))))
    rule = TargetReachedRule(TargetConfig(reach_dist_m=0.2, stay_within_m=0.3, stay_time_s=3.0))
    sq_err, reached, prev = [], 0, home.position
    for dz in (0.0, 0.5):
        for dx, dy in ((1, 0), (1, 1), (0, 1), (0, 0)):
            wp = Waypoint(home.x + dx, home.y + dy, home.z + dz, home.yaw)
            tr = hold(run, wp, 15.0, rule)
            reached += rule.reached
            sq_err += [seg_dist(p, prev, wp.position) for _, p in tr]
            prev = wp.position
    out["square_rmse_m"] = float(np.sqrt(np.mean(np.square(sq_err))))
    out["square_corners_reached"] = f"{reached}/8"
    hold(run, home, 5.0)
    st = run.est.current_state(run.now)
    e0 = st.position - run.to_map(run.truth[-1][1])
    run.blind = True
    hold(run, home, 3.0)
    run.blind = False
    st = run.est.current_state(run.now)
    e1 = st.position - run.to_map(run.truth[-1][1])
    out["deadreckon_drift_m"] = float(np.linalg.norm(e1 - e0))
    hold(run, home, 3.0)
    st = run.est.current_state(run.now)
    s_true = true_scale(run)
    out["scale_error"] = float(abs(st.scale / s_true - 1.0))
    nees = np.array([n for _, n, mode in run.nees if mode == "visual"])
    out["ekf_nees_mean"] = float(np.mean(nees)) if len(nees) else None
    out["ekf_nees_median"] = float(np.median(nees)) if len(nees) else None
    all_filter = [v for k in ("navdata", "altimeter", "slam_fusion") for v in run.timings[k]]
    out["filter_ms_p50"] = float(np.median(all_filter))
    for k, v in run.timings.items():
        out[f"{k}_ms_p50"] = float(np.median(v))
    out["collisions"] = truth.collisions
    out["flight_time_s"] = run.now * 1e-9
    out["wall_time_s"] = time.perf_counter() - wall0
    out["events"] = dict(Counter(e.name for e in run.events))
    run.slam.close()
    drone.close()
    return out

