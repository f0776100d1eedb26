"""PID position controller on the predicted state -> CmdVel (tum_ardrone ``DroneController``).

Structure (per axis, ``e`` = target - predicted pose, map frame):

* P on the error and D on the *estimated velocity* (``d = -v``), both rotated into the body
  frame by the yaw, since ``CmdVel`` tilts are body-frame;
* I integrated in the map frame (rotated at output), bounded so ``|Ki I| <= integral_limit``,
  unwound ``integral_unwind_gain`` x faster when the error changes sign, and killed the first
  time the error crosses zero after a new target;
* climb commands clipped to ``[max_gaz_drop, max_gaz_rise / rise_factor]``, positive ones then
  multiplied by ``rise_factor``; yaw error wrapped to (-pi, pi];
* tilt and yaw damped by ``aggressiveness``, by ``untracked_factor`` while tracking is not GOOD
  and by the scale accuracy; a stale or non-finite state, or no target, gives hover (zeros).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from monoexplore.control.config import PidGains
from monoexplore.fusion.types import FilterState
from monoexplore.geometry.transforms import to_body
from monoexplore.geometry.transforms import wrap_angle as wrap  # one definition (issue 12)
from monoexplore.messages import CmdVel

log = logging.getLogger("monoexplore.control")


@dataclass(frozen=True)
class Waypoint:
    """A target pose in the map frame (metres, radians)."""

    x: float
    y: float
    z: float
    yaw: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])


def integral_increase(i: float, e_dt: float, cap: float, unwind_gain: float) -> float:
    """tum_ardrone's ``i_term_increase``: accumulate, unwind faster on a sign change, bound."""
    if e_dt < 0 < i:
        i = max(0.0, i + unwind_gain * e_dt)
    elif e_dt > 0 > i:
        i = min(0.0, i + unwind_gain * e_dt)
    else:
        i += e_dt
    return min(cap, max(-cap, i))


def gaz_command(p: float, d: float, i: float, g: PidGains) -> float:
    """Asymmetric climb command: clip to [drop, rise/rise_factor], then x rise_factor if up."""
    upper = g.max_gaz_rise / g.rise_factor if g.rise_factor > 0 else g.max_gaz_rise
    u = min(upper, max(g.max_gaz_drop, p + d + i))
    return u * g.rise_factor if u > 0 and g.rise_factor > 0 else u


def damping(state: FilterState, g: PidGains) -> float:
    """tum_ardrone's effective aggressiveness for tilt and yaw."""
    agr = g.aggressiveness
    if not state.tracking_good:
        agr *= g.untracked_factor
    if g.use_scale_accuracy:
        agr *= state.scale_accuracy
    return agr


def _cap(limit: float, ki: float) -> float:
    return limit / ki if ki > 0 else 0.0


class PidController:
    """``set_target`` then ``update(state, now_ns)`` at the control rate."""

    def __init__(self, gains: PidGains | None = None) -> None:
        self.gains = gains or PidGains()
        self.target: Waypoint | None = None
        self._i = np.zeros(4)  # x, y (map frame), z, yaw
        self._last_err: np.ndarray | None = None
        self._fresh = np.zeros(4, dtype=bool)
        self._set_at_ns = 0
        self._last_ns: int | None = None

    def set_target(self, target: Waypoint, now_ns: int) -> None:
        self.target = Waypoint(target.x, target.y, target.z, wrap(target.yaw))
        self._i[:] = 0.0
        self._last_err = None
        self._fresh[:] = True
        self._set_at_ns = int(now_ns)

    def clear_target(self) -> None:
        self.target = None

    def error(self, state: FilterState) -> np.ndarray:
        """Map-frame error (x, y, z, yaw) of ``state`` to the target."""
        t = self.target
        assert t is not None
        p = state.position
        return np.array([t.x - p[0], t.y - p[1], t.z - p[2], wrap(t.yaw - state.yaw)])

    def update(self, state: FilterState, now_ns: int, integrate: bool = True) -> CmdVel:
        """The command toward the target from ``state``; ``integrate=False`` holds the
        integral (the command is overridden this tick -- a brake -- so the error it sees is
        not the PID's to wind up)."""
        dt = 0.0 if self._last_ns is None else max(0.0, (now_ns - self._last_ns) * 1e-9)
        self._last_ns = int(now_ns)
        if self.target is None:
            return CmdVel()
        if state.stale or not (np.all(np.isfinite(state.x))):
            log.warning("hovering: the state is %s", "stale" if state.stale else "not finite")
            return CmdVel()
        g, e = self.gains, self.error(state)
        if integrate:
            self._integrate(e, dt, now_ns)
        yaw = state.yaw
        p_fwd, p_left = to_body(e[:2], yaw)
        d_fwd, d_left = to_body(-state.velocity[:2], yaw)
        i_fwd, i_left = to_body(self._i[:2], yaw)
        agr = damping(state, g)
        roll_pitch = [min(g.max_rp, max(-g.max_rp, agr * (g.kp_rp * p + g.kd_rp * d + g.ki_rp * i)))
                      for p, d, i in ((p_fwd, d_fwd, i_fwd), (p_left, d_left, i_left))]
        gaz = gaz_command(g.kp_gaz * e[2], -g.kd_gaz * state.velocity[2], g.ki_gaz * self._i[2], g)
        yaw_cmd = agr * (g.kp_yaw_per_rad * e[3] - g.kd_yaw_per_radps * state.yaw_rate)
        yaw_cmd = min(g.max_yaw, max(-g.max_yaw, yaw_cmd))
        return CmdVel(roll_pitch[0], roll_pitch[1], gaz, yaw_cmd)

    def _integrate(self, e: np.ndarray, dt: float, now_ns: int) -> None:
        g = self.gains
        caps = (_cap(g.integral_limit_rp, g.ki_rp),) * 2 + (_cap(g.integral_limit_gaz, g.ki_gaz),
                                                          0.0)
        for k in range(3):
            self._i[k] = integral_increase(self._i[k], e[k] * dt, caps[k], g.integral_unwind_gain)
        if self._last_err is not None and (now_ns - self._set_at_ns) * 1e-9 > (
                g.integral_kill_after_s):
            crossed = self._fresh & (self._last_err * e < 0)
            self._i[crossed] = 0.0
            self._fresh &= ~crossed
        self._last_err = e
