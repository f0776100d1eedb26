"""The filter at one instant: EKF mean/covariance plus the baselines its observations need.

:class:`FilterCore` is what the estimator keeps twice (committed at the video stamp, and a
look-ahead copy at the newest navdata) -- so it is small and cheap to :meth:`~FilterCore.copy`.
Measurements must be applied in time order; each ``apply_*`` first predicts up to its stamp.

* navdata: roll/pitch directly; yaw as ``map yaw + offset``, the offset being a random-walk
  nuisance state (the AR.Drone's yaw drifts and starts anywhere) -- so only yaw *changes* inform
  the map yaw until SLAM pins it; velocities (trusted less while SLAM is fused);
* altimeter: ``z = range + ground elevation``, where the ground elevation only changes when the
  range jumps by more than ``altimeter_jump_m`` in one step (a desk edge): the jump itself is
  rejected, so only height *changes* reach the filter.

It also integrates a purely metric odometry (navdata velocities, altimeter changes) that never
sees SLAM -- the metric side of the scale estimator's displacement pairs.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from monoexplore.fusion.config import FusionConfig, VelocityFrame
from monoexplore.fusion.delay import CommandHistory
from monoexplore.fusion.ekf import ekf_predict, ekf_update
from monoexplore.fusion.observations import (
    h_body_velocity_fast,
    h_heading_velocity,
    h_height,
    h_pose,
)
from monoexplore.fusion.types import STATE_DIM, S
from monoexplore.geometry.transforms import rpy_to_matrix
from monoexplore.geometry.transforms import wrap_angle as wrap  # one definition (issue 12)

_NS = 1e-9
_ZERO_U = np.zeros(4)


@dataclass(frozen=True, slots=True)
class NavSample:
    """The navdata fields the filter uses, at their (offset-corrected) capture time."""

    t_ns: int
    roll: float
    pitch: float
    yaw: float
    vx: float
    vy: float
    vz: float
    commands_act: bool


class FilterCore:
    """EKF state at ``t_ns`` with observation baselines and metric odometry."""

    def __init__(self, cfg: FusionConfig, t_ns: int) -> None:
        self.cfg = cfg
        self.t_ns = int(t_ns)
        self.x = np.zeros(STATE_DIM)
        var = np.full(STATE_DIM, cfg.initial_velocity_std_mps**2)
        var[[S.X, S.Y, S.YAW]] = 1e-8  # the map frame is defined by the take-off pose
        var[S.Z] = cfg.initial_height_std_m**2
        var[[S.ROLL, S.PITCH]] = cfg.initial_attitude_std_rad**2
        var[S.NAV_YAW_OFFSET] = math.pi**2  # unknown until the first navdata
        self.P = np.diag(var)
        self.last_range: float | None = None
        self.ground_elevation_m = 0.0
        self.jump_count = 0
        self.z_initialised = False
        self.last_nav: NavSample | None = None
        self.odometry = np.zeros(3)  # metric displacement since start (navdata + altimeter)
        self.slam_active = False
        self.commands_act = False
        self.last_key: tuple[int, int] = (self.t_ns, -1)  # (stamp, stream rank) last applied
        self._max_step_ns = int(cfg.delay.max_predict_step_ms * 1e6)

    def copy(self) -> FilterCore:
        c = copy.copy(self)
        c.x, c.P, c.odometry = self.x.copy(), self.P.copy(), self.odometry.copy()
        return c

    # --- prediction ---------------------------------------------------------------------------

    def predict_to(self, t_ns: int, commands: CommandHistory) -> None:
        """Roll the filter forward to ``t_ns`` in steps of at most ``max_predict_step_ms``,
        splitting at every instant the acting command changes."""
        m, q = self.cfg.motion, self.cfg.process
        while self.t_ns < t_ns:
            t_next = min(t_ns, self.t_ns + self._max_step_ns)
            change = commands.next_change_after(self.t_ns)
            if change is not None and change < t_next:
                t_next = change
            u = commands.at(self.t_ns) if self.commands_act else _ZERO_U
            self.x, self.P = ekf_predict(self.x, self.P, u, (t_next - self.t_ns) * _NS, m, q)
            self.t_ns = t_next

    # --- observations -------------------------------------------------------------------------

    def apply_navdata(self, nav: NavSample, commands: CommandHistory) -> float:
        """Fuse one navdata packet (eq. 3.27 ``h_IMU``) as one joint update; returns the NIS.

        Rows: roll, pitch, [yaw increment], vx, vy, [vz] -- built in place, since this runs at
        the navdata rate (the stacked ``h_*`` functions are the reference)."""
        self.predict_to(nav.t_ns, commands)
        self.commands_act = nav.commands_act
        cfg, n, x = self.cfg, self.cfg.noise, self.x
        z_yaw = self._navdata_yaw(nav.yaw)
        with_vz = cfg.use_navdata_vz and cfg.velocity_frame is VelocityFrame.BODY
        m = 4 + (z_yaw is not None) + with_vz
        H = np.zeros((m, STATE_DIM))
        z, zp, r = np.empty(m), np.empty(m), np.empty(m)
        ang = np.zeros(m, dtype=bool)
        H[0, S.ROLL] = H[1, S.PITCH] = 1.0
        z[:2], zp[:2], r[:2], ang[:2] = (nav.roll, nav.pitch), x[S.ROLL : S.PITCH + 1], (
            n.navdata_attitude_rad**2), True
        k = 2
        if z_yaw is not None:
            H[2, S.YAW] = H[2, S.NAV_YAW_OFFSET] = 1.0
            z[2], zp[2], ang[2] = z_yaw, x[S.YAW] + x[S.NAV_YAW_OFFSET], True
            r[2] = n.navdata_yaw_rad**2
            k = 3
        v_var = n.navdata_velocity_mps**2
        if self.slam_active:
            v_var *= n.navdata_velocity_var_factor_slam
        if cfg.velocity_frame is VelocityFrame.HEADING:
            zv, Hv, _ = h_heading_velocity(x)
            H[k : k + 2] = Hv
            zp[k : k + 2] = zv
        else:
            zp[k:] = h_body_velocity_fast(x, H, k, with_vz)
        z[k], z[k + 1], r[k : k + 2] = nav.vx, nav.vy, v_var
        if with_vz:
            z[k + 2], r[k + 2] = nav.vz, n.navdata_vz_mps**2
        self.x, self.P, nis = ekf_update(x, self.P, z, zp, H, r, ang)
        self._integrate_odometry(nav)
        self.last_nav = nav
        return nis

    def _navdata_yaw(self, nav_yaw: float) -> float | None:
        """The yaw observation, or None after re-initialising the offset on a jump (a
        navdata yaw reset): the offset restarts from this reading, the map yaw is kept."""
        if self.last_nav is None:
            return nav_yaw
        pred = self.x[S.YAW] + self.x[S.NAV_YAW_OFFSET]
        if abs(wrap(nav_yaw - pred)) > self.cfg.yaw_rebase_rad:
            k = S.NAV_YAW_OFFSET
            self.x[k] = wrap(nav_yaw - self.x[S.YAW])
            self.P[k, :] = self.P[:, k] = 0.0
            self.P[k, k] = self.P[S.YAW, S.YAW] + self.cfg.noise.navdata_yaw_rad**2
            return None
        return nav_yaw

    def _integrate_odometry(self, nav: NavSample) -> None:
        if self.last_nav is None:
            return
        dt = (nav.t_ns - self.last_nav.t_ns) * _NS
        vz = nav.vz if self.cfg.use_navdata_vz else 0.0
        if self.cfg.velocity_frame is VelocityFrame.HEADING:
            c, s = math.cos(self.x[S.YAW]), math.sin(self.x[S.YAW])
            v_map = (c * nav.vx - s * nav.vy, s * nav.vx + c * nav.vy)
        else:
            R = rpy_to_matrix(self.x[S.ROLL], self.x[S.PITCH], self.x[S.YAW])
            v_map = R[:2] @ np.array([nav.vx, nav.vy, vz])
        self.odometry[0] += v_map[0] * dt
        self.odometry[1] += v_map[1] * dt

    def apply_altimeter(self, t_ns: int, range_m: float, commands: CommandHistory) -> bool:
        """Fuse an ultrasound range; returns True if it was rejected as a jump (desk edge)."""
        self.predict_to(t_ns, commands)
        if not math.isfinite(range_m):  # no echo: the next reading starts a new baseline
            self.last_range = None
            return False
        jumped = False
        if self.last_range is None:
            if not self.z_initialised:
                self.x[S.Z] = range_m + self.ground_elevation_m
                self.P[S.Z, :] = self.P[:, S.Z] = 0.0
                self.P[S.Z, S.Z] = self.cfg.noise.altimeter_m**2
                self.z_initialised = True
            elif abs(range_m + self.ground_elevation_m - self.x[S.Z]) > self.cfg.altimeter_jump_m:
                self.ground_elevation_m = float(self.x[S.Z]) - range_m
                self.jump_count += 1
                jumped = True
        else:
            d = range_m - self.last_range
            if abs(d) > self.cfg.altimeter_jump_m:
                self.ground_elevation_m -= d
                self.jump_count += 1
                jumped = True
            else:
                self.odometry[2] += d
        self.last_range = range_m
        if not jumped:
            zp, H, ang = h_height(self.x)
            z = np.array([range_m + self.ground_elevation_m])
            r = np.array([self.cfg.noise.altimeter_m**2])
            self.x, self.P, _ = ekf_update(self.x, self.P, z, zp, H, r, ang)
        return jumped

    def apply_pose(self, t_ns: int, pose: np.ndarray, commands: CommandHistory) -> float:
        """Fuse a SLAM pose already converted to the map frame: (x, y, z, roll, pitch, yaw)."""
        self.predict_to(t_ns, commands)
        n = self.cfg.noise
        r = np.array([n.slam_xy_m, n.slam_xy_m, n.slam_z_m, n.slam_rp_rad, n.slam_rp_rad,
                      n.slam_yaw_rad]) ** 2
        zp, H, ang = h_pose(self.x)
        self.x, self.P, nis = ekf_update(self.x, self.P, pose, zp, H, r, ang)
        return nis

    def shift_height(self, dz: float) -> None:
        """Move the height estimate by ``dz`` metres (altitude recalibration, thesis §5.3)."""
        self.x[S.Z] += dz

    def shift_xy(self, dx: float, dy: float) -> None:
        """Move the horizontal position estimate (a relocation, issue 11)."""
        self.x[S.X] += dx
        self.x[S.Y] += dy

    def turn_yaw(self, dyaw: float) -> None:
        """Turn the map yaw estimate by ``dyaw``; the navdata yaw offset takes the opposite
        turn, so that ``navdata yaw = yaw + offset`` still holds (a relocation, issue 11)."""
        self.x[S.YAW] = wrap(float(self.x[S.YAW]) + dyaw)
        self.x[S.NAV_YAW_OFFSET] = wrap(float(self.x[S.NAV_YAW_OFFSET]) - dyaw)

    def scale_about(self, fixed_point: np.ndarray, ratio: float) -> None:
        """Positions become ``f + ratio (p - f)`` (map rescale); covariance follows."""
        f = np.asarray(fixed_point, dtype=float)
        self.x[0:3] = f + ratio * (self.x[0:3] - f)
        J = np.ones(STATE_DIM)
        J[0:3] = ratio
        self.P = self.P * np.outer(J, J)
