"""(ours, issue 11) Does the fused pose move the way the drone moves? A check of the EKF's
position against the navdata odometry, which never sees the SLAM.

The fused pose follows the SLAM while it tracks. A SLAM that tracks the wrong thing -- a
pose stuck on a far poster while the drone flies on, a map relocalised into the wrong place --
keeps saying "tracking good", and the planner flies on a pose that is metres off (the two
contacts of the fresh test grid of 2026-12-18, gen-2015 and gen-2016). The bottom camera's
optical-flow velocities (navdata) are metric and independent of the front camera: over a
short window the fused displacement must agree with their integral.

``residual = | d_fused - R(yaw offset) d_odometry |`` over the last ``window_s``, where the
odometry integrates the navdata velocities (heading frame) with the navdata (gyro) yaw and the
yaw offset is fused yaw - navdata yaw now (the gyro's yaw starts anywhere and drifts slowly).
Residuals above ``max_residual_m + relative * |d_odometry|`` for ``hold_s`` in a row trip it --
as does a yaw offset that turned by more than ``max_yaw_deg`` (+ the gyro's drift allowance)
from the anchor's (below): the residual cannot see a wrong yaw, it turns the odometry by it.
Thresholds from training flights (scripts/tuning/pose_odometry.py; docs/mission.md): airlab
seed 1 max 0.25 m over 869 windows, gen-16 max 0.34 m; gen-2015's stuck pose 0.5-1.3 m for
over 100 s before its contact.

It also keeps an **anchor**: the fused pose at the start of the last window found
consistent (residual at most half the bound), with the odometry and the yaw offset at that
moment. ``expected_xy()`` is where the odometry says the drone is now, counted from that
anchor (and ``expected_yaw()`` the gyro's yaw with the anchor's offset): after an
inconsistency, or when the SLAM's alignment is rejected, the mission moves the fused pose
there (``StateEstimator.relocate``) instead of carrying the SLAM's error into the next map.

A plain object fed by the communication node (inline, deterministic); ``reset`` (the windows,
not the odometry nor the anchor) after a relocation (the one jump the mission makes itself) or
when the mission leaves the states that fly on the map. Not on a rescale, a new map or a
restored alignment: none of them should move the drone's own pose by much (a rescale keeps
the drone's recent position fixed, a new map is aligned to the estimate), and when one does
it is exactly the error to catch -- gen-2015 (training) relocalised into a kept map whose
alignment put the drone 0.75 m off, 3 s before a contact.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from monoexplore.errors import ConfigError
from monoexplore.geometry.transforms import wrap_angle


@dataclass(frozen=True)
class ConsistencyConfig:
    enabled: bool = True
    window_s: float = 3.0  # displacement window
    max_residual_m: float = 0.45  # training max 0.34 m (gen-16), 0.25 m (airlab)
    relative: float = 0.2  # + this fraction of the odometry's travel in the window
    # above the bound this long in a row -> inconsistent; 0.5 s: gen-2015's second contact
    # came 1.4 s after its relocalisation jump, and 0.5 s gave no extra trip in six
    # training flights (scripts/tuning/pose_odometry.py: replay_check)
    hold_s: float = 0.5
    max_nav_gap_s: float = 0.5  # a navdata gap longer than this restarts the window
    # the fused yaw against the gyro: fused yaw - navdata yaw is constant but for the gyro's
    # drift (0.002 rad/s bias in the simulator, AR.Drone-like) -- a turn of it is a SLAM
    # yaw error, which the displacement residual cannot see (it turns the odometry by the
    # current offset). gen-2015 (22 Dec): the offset went from 14.5 to -24 deg in 8 s while
    # the pose stuck, and the next map carried the 38 deg into a wall.
    max_yaw_deg: float = 10.0
    yaw_drift_degps: float = 0.15  # + this per second since the anchor

    def __post_init__(self) -> None:
        for name in ("window_s", "max_residual_m", "hold_s", "max_nav_gap_s", "max_yaw_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"consistency.{name} must be > 0, got {v}")
        for name in ("relative", "yaw_drift_degps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"consistency.{name} must be >= 0, got {v}")


class PoseOdometryCheck:
    """Feed ``on_nav`` (every navdata packet) and ``on_pose`` (the fused pose, e.g. every
    control tick); ``update(now)`` is True once the residual has stayed above its bound for
    ``hold_s``. ``residual()`` is the last window's (None while the window is not full)."""

    def __init__(self, config: ConsistencyConfig | None = None) -> None:
        self.config = config or ConsistencyConfig()
        self._odo = (0.0, 0.0)  # cumulative odometry (gyro-yaw frame), kept across resets
        self._nav_t: int | None = None
        self._nav_yaw = 0.0
        #: (fused x, y, fused yaw - gyro yaw, odometry x, y, stamp) at the last consistent
        #: window's start
        self.anchor: tuple[float, float, float, float, float, int] | None = None
        self.last_yaw_dev_deg: float | None = None
        self.reset()

    def reset(self) -> None:
        """Restart the windows (the odometry and the anchor are kept)."""
        self._nt: list[int] = []  # navdata stamps, odometry (x, y), gyro yaw
        self._nv: list[tuple[float, float, float]] = []
        self._pt: list[int] = []  # fused pose stamps, (x, y, yaw)
        self._pv: list[tuple[float, float, float]] = []
        self._above_since: int | None = None
        self._start: tuple[tuple[float, float, float], tuple[float, float, float], int] = (
            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
        self.last_residual: float | None = None
        self.last_travel_m = 0.0

    def on_nav(self, t_ns: int, vx: float, vy: float, yaw: float) -> None:
        if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(yaw)):
            return  # a bad packet integrates nothing (the gap rule restarts a long run)
        if self._nav_t is not None:
            dt = (t_ns - self._nav_t) * 1e-9
            if dt <= 0:
                return
            if dt > self.config.max_nav_gap_s:  # unknown motion: no window, no anchor
                self.reset()
                self.anchor = None
            else:
                c, s = math.cos(yaw), math.sin(yaw)
                self._odo = (self._odo[0] + dt * (c * vx - s * vy),
                             self._odo[1] + dt * (s * vx + c * vy))
        self._nav_t, self._nav_yaw = t_ns, yaw
        self._nt.append(t_ns)
        self._nv.append((self._odo[0], self._odo[1], yaw))
        self._trim(self._nt, self._nv, t_ns)

    def on_pose(self, t_ns: int, x: float, y: float, yaw: float) -> None:
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            return
        if self._pt and t_ns <= self._pt[-1]:
            return
        self._pt.append(t_ns)
        self._pv.append((x, y, yaw))
        self._trim(self._pt, self._pv, t_ns)

    def _trim(self, ts: list[int], vs: list, now_ns: int) -> None:
        keep = now_ns - int((self.config.window_s + 1.0) * 1e9)
        i = bisect.bisect_left(ts, keep)
        if i > 0:
            del ts[:i], vs[:i]

    def residual(self) -> float | None:
        """The last window's residual (m), or None while either series spans less."""
        w = int(self.config.window_s * 1e9)
        if not self._pt or not self._nt:
            return None
        t1 = min(self._pt[-1], self._nt[-1])
        t0 = t1 - w
        if self._pt[0] > t0 or self._nt[0] > t0:
            return None
        p0, p1 = self._at(self._pt, self._pv, t0), self._at(self._pt, self._pv, t1)
        n0, n1 = self._at(self._nt, self._nv, t0), self._at(self._nt, self._nv, t1)
        self._start = (p0, n0, t0)
        off = p1[2] - n1[2]
        c, s = math.cos(off), math.sin(off)
        ox, oy = n1[0] - n0[0], n1[1] - n0[1]
        dx, dy = (p1[0] - p0[0]) - (c * ox - s * oy), (p1[1] - p0[1]) - (s * ox + c * oy)
        self.last_travel_m = math.hypot(ox, oy)
        return math.hypot(dx, dy)

    @staticmethod
    def _at(ts: list[int], vs: list, t: int) -> tuple[float, float, float]:
        """The last sample at or before ``t``."""
        i = max(bisect.bisect_right(ts, t) - 1, 0)
        return vs[i]

    def expected_xy(self) -> tuple[float, float] | None:
        """Where the navdata odometry puts the drone now, from the anchor (map frame)."""
        if self.anchor is None:
            return None
        ax, ay, off, ox, oy, _ = self.anchor
        dx, dy = self._odo[0] - ox, self._odo[1] - oy
        c, s = math.cos(off), math.sin(off)
        return ax + c * dx - s * dy, ay + s * dx + c * dy

    def expected_yaw(self) -> float | None:
        """The map yaw the gyro gives now, with the anchor's offset."""
        if self.anchor is None or self._nav_t is None:
            return None
        return float(wrap_angle(self._nav_yaw + self.anchor[2]))

    def _yaw_deviation_deg(self) -> float | None:
        if self.anchor is None or not self._pv or not self._nv:
            return None
        off = self._pv[-1][2] - self._nv[-1][2]
        return abs(math.degrees(float(wrap_angle(off - self.anchor[2]))))

    def update(self, now_ns: int) -> bool:
        cfg = self.config
        if not cfg.enabled:
            return False
        r = self.residual()
        self.last_residual = r
        dev = self._yaw_deviation_deg()
        self.last_yaw_dev_deg = dev
        yaw_bound = (None if self.anchor is None else cfg.max_yaw_deg
                     + cfg.yaw_drift_degps * max(now_ns - self.anchor[5], 0) * 1e-9)
        yaw_ok = dev is None or yaw_bound is None or dev <= yaw_bound / 2
        if r is not None and r <= cfg.max_residual_m / 2 and yaw_ok:
            # the window's start: a pose the whole window has confirmed (its end may
            # already be the first second of a divergence)
            (px, py, pyaw), (ox, oy, nyaw), t0 = self._start
            self.anchor = (px, py, pyaw - nyaw, ox, oy, t0)
        disp_bad = r is not None and r > cfg.max_residual_m + cfg.relative * self.last_travel_m
        yaw_bad = dev is not None and yaw_bound is not None and dev > yaw_bound
        if not (disp_bad or yaw_bad):
            self._above_since = None
            return False
        if self._above_since is None:
            self._above_since = now_ns
        return (now_ns - self._above_since) * 1e-9 >= cfg.hold_s
