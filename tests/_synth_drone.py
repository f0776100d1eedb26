"""A synthetic AR.Drone for the fusion/control tests: the motion model with known constants as
the truth, white acceleration noise, and the sensors the estimator consumes -- navdata, the
ultrasound altimeter (over an optional desk) and SLAM poses in a SLAM frame of known
similarity -- each with its own rate, noise and latency. Not the project's simulator."""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from monoexplore.fusion.alignment import camera_pose_from_state
from monoexplore.fusion.config import MotionModelParams, ProcessNoise
from monoexplore.fusion.motion_model import clip_command, motion_model
from monoexplore.fusion.types import STATE_DIM, S, SlamObservation, TrackingQuality
from monoexplore.geometry.transforms import make_T, rot_x, rot_y, rot_z, rpy_to_matrix
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Navdata

MS = 1_000_000


@dataclass
class SynthConfig:
    params: MotionModelParams = field(default_factory=MotionModelParams)
    process: ProcessNoise = field(default_factory=lambda: ProcessNoise(
        accel_xy_mps2=0.3, accel_z_mps2=0.2, attitude_rate_radps=0.05, yaw_accel_radps2=0.2))
    nav_rate_hz: float = 100.0
    alt_rate_hz: float = 25.0
    video_rate_hz: float = 30.0
    nav_latency_ms: float = 10.0
    alt_latency_ms: float = 10.0
    video_latency_ms: float = 75.0
    control_delay_ms: float = 100.0
    sigma_att: float = math.radians(1.0)
    sigma_yaw: float = math.radians(1.0)
    yaw_drift_rad_per_sqrt_s: float = 0.0
    sigma_vel: float = 0.08
    sigma_alt: float = 0.01
    sigma_slam_pos_m: float = 0.05
    sigma_slam_rot: float = math.radians(1.0)
    slam_scale: float = 2.5  # metres per SLAM unit (the truth the estimator must find)
    start_height_m: float = 1.0
    floor: Callable[[float, float], float] = lambda x, y: 0.0
    vision: Callable[[float], TrackingQuality] = lambda t: TrackingQuality.GOOD
    remap_at_s: float | None = None  # the SLAM starts a new map (new frame and scale) then
    return_at_s: float | None = None  # and relocalises back into the first map then
    dt_truth_s: float = 0.001
    seed: int = 0


class SynthDrone:
    """Truth + sensors. ``send`` a command, ``spin`` time forward, get what *arrived*."""

    def __init__(self, cfg: SynthConfig | None = None) -> None:
        self.cfg = c = cfg or SynthConfig()
        self.rng = np.random.default_rng(c.seed)
        self.x = np.zeros(STATE_DIM)
        self.x[S.Z] = c.start_height_m
        self.x[S.NAV_YAW_OFFSET] = 0.3  # navdata yaw starts anywhere, then drifts
        self.t_ns = 0
        self._cmds: list[tuple[int, np.ndarray]] = [(0, np.zeros(4))]
        self._k = 0
        self._pending: list[tuple[int, int, object]] = []
        self._n = 0
        self._next = {"nav": 0, "alt": 0, "video": 0}
        self.truth_t: list[int] = [0]
        self.truth_x: list[np.ndarray] = [self.x.copy()]
        R_ms = rot_z(0.7) @ rot_x(0.2)  # SLAM frame orientation in the map
        self.G = (c.slam_scale, R_ms, np.array([0.4, -0.3, 0.9]))  # p_map = s R p_slam + t

    # --- interface ----------------------------------------------------------------------------

    def send(self, cmd: CmdVel) -> None:
        u = np.array([cmd.linear_x, cmd.linear_y, cmd.linear_z, cmd.angular_z])
        self._cmds.append((self.t_ns + int(self.cfg.control_delay_ms * MS), u))

    def spin(self, duration_ns: int) -> list[tuple[int, object]]:
        """Advance; return ``(arrival_ns, message)`` that arrived, in arrival order."""
        end = self.t_ns + duration_ns
        dt_ns = int(self.cfg.dt_truth_s * 1e9)
        while self.t_ns < end:
            self._sample_sensors()
            self._step_truth(dt_ns)
        out = []
        while self._pending and self._pending[0][0] <= end:
            arr, _, msg = heapq.heappop(self._pending)
            out.append((arr, msg))
        return out

    def truth_at(self, t_ns: int) -> np.ndarray:
        k = min(round(t_ns / (self.cfg.dt_truth_s * 1e9)), len(self.truth_x) - 1)
        return self.truth_x[k]

    # --- internals ----------------------------------------------------------------------------

    def _u(self) -> np.ndarray:
        while self._k + 1 < len(self._cmds) and self._cmds[self._k + 1][0] <= self.t_ns:
            self._k += 1
        return clip_command(self._cmds[self._k][1], self.cfg.params)

    def _step_truth(self, dt_ns: int) -> None:
        c, dt = self.cfg, dt_ns * 1e-9
        x = motion_model(self.x, self._u(), dt, c.params)
        q = c.process
        w = self.rng.standard_normal(6) * np.sqrt(dt)
        x[S.VX] += q.accel_xy_mps2 * w[0]
        x[S.VY] += q.accel_xy_mps2 * w[1]
        x[S.VZ] += q.accel_z_mps2 * w[2]
        x[S.ROLL] += q.attitude_rate_radps * w[3]
        x[S.PITCH] += q.attitude_rate_radps * w[4]
        x[S.YAW_RATE] += q.yaw_accel_radps2 * w[5]
        self.x = x
        self.t_ns += dt_ns
        x[S.NAV_YAW_OFFSET] += c.yaw_drift_rad_per_sqrt_s * math.sqrt(dt) * self.rng.normal()
        self.truth_t.append(self.t_ns)
        self.truth_x.append(x.copy())

    def _due(self, key: str, rate: float) -> bool:
        if self.t_ns >= self._next[key]:
            self._next[key] += int(1e9 / rate)
            return True
        return False

    def _push(self, latency_ms: float, msg: object) -> None:
        self._n += 1
        heapq.heappush(self._pending, (self.t_ns + int(latency_ms * MS), self._n, msg))

    def _range(self) -> float:
        c, x = self.cfg, self.x
        return float(x[S.Z] - c.floor(x[S.X], x[S.Y]) + self.rng.normal(0, c.sigma_alt))

    def _sample_sensors(self) -> None:
        c, x, rng = self.cfg, self.x, self.rng
        hdr = Header(self._n, self.t_ns, "base_link")
        if self._due("nav", c.nav_rate_hz):
            vb = rpy_to_matrix(x[S.ROLL], x[S.PITCH], x[S.YAW]).T @ x[S.VX : S.VZ + 1]
            vb = vb + rng.normal(0, c.sigma_vel, 3)
            yaw = x[S.YAW] + x[S.NAV_YAW_OFFSET] + rng.normal(0, c.sigma_yaw)
            self._push(c.nav_latency_ms, Navdata(
                hdr, float(x[S.ROLL] + rng.normal(0, c.sigma_att)),
                float(x[S.PITCH] + rng.normal(0, c.sigma_att)),
                float(math.remainder(yaw, 2 * math.pi)), float(vb[0]), float(vb[1]),
                float(vb[2]), self._range(), 90.0, FlightState.FLYING))
        if self._due("alt", c.alt_rate_hz):
            self._push(c.alt_latency_ms, Altimeter(hdr, self._range()))
        if self._due("video", c.video_rate_hz):
            self._push(c.video_latency_ms, self._slam_observation())

    def _slam_observation(self) -> SlamObservation:
        c, x, rng = self.cfg, self.x, self.rng
        T = camera_pose_from_state(x[S.ROLL], x[S.PITCH], x[S.YAW], x[0:3], np.zeros(3))
        T[:3, 3] += rng.normal(0, c.sigma_slam_pos_m, 3)
        w = rng.normal(0, c.sigma_slam_rot, 3)
        T[:3, :3] = T[:3, :3] @ rot_z(w[2]) @ rot_y(w[1]) @ rot_x(w[0])
        map_id = 0
        t = self.t_ns * 1e-9
        if c.remap_at_s is not None and t >= c.remap_at_s and not (
                c.return_at_s is not None and t >= c.return_at_s):
            map_id = 1
            self._G0 = getattr(self, "_G0", self.G)
            self.G = (c.slam_scale * 0.6, rot_z(-1.2) @ rot_y(0.1), np.array([-1.0, 0.5, 0.2]))
        elif hasattr(self, "_G0"):
            self.G = self._G0  # back in the first map: its frame and scale
        s, R, t = self.G
        T_slam = make_T(R.T @ T[:3, :3], R.T @ (T[:3, 3] - t) / s)
        return SlamObservation(self.t_ns, T_slam, c.vision(self.t_ns * 1e-9), map_id)


def feed(est, msgs: list[tuple[int, object]]) -> list:
    """Hand arrived messages to a StateEstimator in arrival order; returns its events."""
    events = []
    for _, m in msgs:
        if isinstance(m, Navdata):
            events += est.on_navdata(m)
        elif isinstance(m, Altimeter):
            events += est.on_altimeter(m)
        else:
            events += est.on_slam(m)
    return events


def stamp_of(msg: object) -> int:
    return msg.stamp_ns if isinstance(msg, SlamObservation) else msg.header.stamp_ns


def matched_noise(c: SynthConfig):
    """The filter's ObservationNoise equal to the synthetic sensors' noise."""
    from monoexplore.fusion.config import ObservationNoise

    return ObservationNoise(
        navdata_velocity_mps=c.sigma_vel, navdata_velocity_var_factor_slam=1.0,
        navdata_attitude_rad=c.sigma_att, navdata_yaw_rad=c.sigma_yaw, altimeter_m=c.sigma_alt,
        slam_xy_m=c.sigma_slam_pos_m, slam_z_m=c.sigma_slam_pos_m, slam_rp_rad=c.sigma_slam_rot,
        slam_yaw_rad=c.sigma_slam_rot)


def run_core(drone: SynthDrone, msgs, cfg, use_slam: bool = True, on_update=None):
    """Drive a bare FilterCore with ``msgs`` in capture order, SLAM poses mapped into the map
    frame with the drone's true similarity (no alignment/scale estimation involved)."""
    from monoexplore.fusion.alignment import Similarity, body_pose_from_camera
    from monoexplore.fusion.core import FilterCore, NavSample
    from monoexplore.fusion.delay import CommandHistory

    cmds = CommandHistory(0)
    G = Similarity(*drone.G)
    core = None
    for _, m in sorted(msgs, key=lambda am: (stamp_of(am[1]), am[0])):
        if isinstance(m, Navdata):
            if core is None:
                core = FilterCore(cfg, m.header.stamp_ns)
            core.apply_navdata(NavSample(m.header.stamp_ns, m.roll_rad, m.pitch_rad, m.yaw_rad,
                                         m.vx_mps, m.vy_mps, m.vz_mps, True), cmds)
        elif core is None:
            continue
        elif isinstance(m, Altimeter):
            core.apply_altimeter(m.header.stamp_ns, m.range_m, cmds)
        elif use_slam:
            core.apply_pose(m.stamp_ns, body_pose_from_camera(G.camera_in_map(m.T_slam_cam),
                                                              np.zeros(3)), cmds)
        else:
            continue
        if on_update is not None:
            on_update(core)
    return core
