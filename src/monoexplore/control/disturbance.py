"""A horizontal disturbance observer on navdata, and the tilt that cancels what it sees (ours,
issue 14).

Why: the PID's roll/pitch integral is off (tum_ardrone's ``Ki_rp`` 0) and is reset at every new
target; the navdata-odometry hold and the firmware's hover are proportional on position or
velocity. A steady force on the hull -- a draught -- therefore leaves each of them a standing
error: ~0.3 m for the hold, a steady ~0.09 m/s slide for the firmware hover, and a climb
command without tilt (autoInit's moves) no horizontal hold at all. Under a 0.3 m/s^2 drift they
slid a drone into walls (fault matrix on 78eb6be: 10 contacts, gen-1001; 1379e98: 3).

What: the acceleration a drone holding altitude gets from its measured attitude is known
physics, ``(g tan p, -g tan r / cos p)`` in the heading frame, less linear drag ``c1 v``
(tum_ardrone's motion model). What the navdata velocity does beyond that is the disturbance.
Per horizontal axis, in the navdata's yaw frame (the force is fixed in the room), a Luenberger
observer on the augmented state ``(v, w)``::

    v' = a_tilt - c1 v + w        w' = 0
    v_hat += dt (a_tilt - c1 v_hat + w_hat + L1 r)      w_hat += dt L2 r,   r = v_nav - v_hat

with both poles at ``-1/tau`` (``L1 = 2/tau - c1``, ``L2 = 1/tau^2``). The estimate is *used*
once it has stood above ``engage_mps2`` for ``engage_after_s`` while within ``steady_fraction``
of its peak since (released below ``release_mps2``): below the threshold it is the size of what
the sensors cannot tell from a force (a 0.2 deg attitude bias is 0.034 m/s^2) and of the room's
own air; a gust's estimate lags the gust's end and decays from its peak -- compensating it
would push the drone back past where it was (a gust is the speed brake's). The feedforward
tilt is ``-w / (g max_tilt)`` per unit command, its size bounded.

Inputs: navdata only (attitude, heading-frame velocities, yaw, flight state) -- a sensor, like
the hold it corrects. Non-finite samples are skipped; a residual above ``max_residual_mps`` (a
spike) does not correct; a gap longer than ``max_gap_s`` re-seeds the velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from monoexplore.errors import ConfigError
from monoexplore.fusion.config import ranged, validate_ranges
from monoexplore.geometry.transforms import to_body, to_map
from monoexplore.messages import CmdVel, FlightState, Navdata

_G = 9.81
_FLYING = (FlightState.FLYING, FlightState.HOVERING)


@dataclass(frozen=True)
class DisturbanceConfig:
    enabled: bool = True
    tau_s: float = ranged(1.5, 0.1, 30.0, "observer time constant (both poles at -1/tau)")
    drag_per_s: float = ranged(0.58, 0.0, 20.0, "tum_ardrone c1: linear drag")
    engage_mps2: float = ranged(0.1, 0.0, 5.0, "compensate once the estimate exceeds this")
    release_mps2: float = ranged(0.06, 0.0, 5.0, "... and until it falls below this")
    engage_after_s: float = ranged(5.0, 0.0, 60.0, "above engage_mps2 this long first")
    steady_fraction: float = ranged(0.8, 0.0, 1.0, "... and at least this part of its peak")
    max_compensation_mps2: float = ranged(1.0, 0.0, 5.0, "bound on the cancelled force")
    max_tilt_rad: float = ranged(math.radians(12.0), 0.01, 1.0,
                                 "tilt of a unit roll/pitch command (AR.Drone indoors: 12 deg)")
    max_residual_mps: float = ranged(1.0, 0.01, 10.0, "a larger velocity residual is a spike")
    max_gap_s: float = ranged(0.2, 0.01, 5.0, "a longer navdata gap re-seeds the velocity")

    def __post_init__(self) -> None:
        validate_ranges(self)
        if self.release_mps2 > self.engage_mps2:
            raise ConfigError("control.disturbance.release_mps2 must not exceed engage_mps2")


def tilt_acceleration(roll: float, pitch: float) -> tuple[float, float]:
    """Heading-frame (forward, left) acceleration of a thrust that holds altitude."""
    return _G * math.tan(pitch), -_G * math.tan(roll) / math.cos(pitch)


class DisturbanceObserver:
    """``update(navdata)`` on each navdata; ``compensate(cmd, yaw)`` on a tilt command."""

    def __init__(self, config: DisturbanceConfig | None = None) -> None:
        self.config = c = config or DisturbanceConfig()
        self.l1 = max(0.0, 2.0 / c.tau_s - c.drag_per_s)
        self.l2 = 1.0 / c.tau_s**2
        self.v: list[float] | None = None  # velocity estimate, navdata yaw frame
        self.w = [0.0, 0.0]  # disturbance estimate (m/s^2), navdata yaw frame
        self.engaged = False
        self.engagements = 0
        self.spikes = 0
        self._t: int | None = None
        self._above_ns: int | None = None  # since when the estimate is above engage
        self._peak = 0.0  # its largest magnitude since

    def reset(self) -> None:
        self.v, self.w, self.engaged, self._t = None, [0.0, 0.0], False, None
        self._above_ns, self._peak = None, 0.0

    @property
    def magnitude(self) -> float:
        return math.hypot(*self.w)

    def update(self, n: Navdata) -> None:
        if n.state not in _FLYING:
            self.reset()  # on the ground, taking off or landing: the model does not hold
            return
        vals = (n.roll_rad, n.pitch_rad, n.yaw_rad, n.vx_mps, n.vy_mps)
        if not all(math.isfinite(v) for v in vals):
            return
        t, c = n.header.stamp_ns, self.config
        vm = to_map((n.vx_mps, n.vy_mps), n.yaw_rad)
        if self.v is None or self._t is None or (t - self._t) * 1e-9 > c.max_gap_s:
            self.v, self._t = list(vm), t
            return
        dt = (t - self._t) * 1e-9
        if dt <= 0.0:
            return
        self._t = t
        a = to_map(tilt_acceleration(n.roll_rad, n.pitch_rad), n.yaw_rad)
        r = (vm[0] - self.v[0], vm[1] - self.v[1])
        spike = math.hypot(*r) > c.max_residual_mps
        self.spikes += spike
        for k in range(2):
            rk = 0.0 if spike else r[k]
            self.v[k] += dt * (a[k] - c.drag_per_s * self.v[k] + self.w[k] + self.l1 * rk)
            self.w[k] += dt * self.l2 * rk
        m = self.magnitude
        if m <= c.engage_mps2:
            self._above_ns, self._peak = None, 0.0
        elif self._above_ns is None:
            self._above_ns, self._peak = t, m
        self._peak = max(self._peak, m)
        # a force that stands: above the threshold for engage_after_s and still at least
        # steady_fraction of its peak since (an estimate decaying after a gust is not)
        steady = (self._above_ns is not None and m >= c.steady_fraction * self._peak
                  and (t - self._above_ns) * 1e-9 >= c.engage_after_s)
        if not self.engaged and steady:
            self.engaged, self.engagements = True, self.engagements + 1
        elif self.engaged and m < c.release_mps2:
            self.engaged = False

    def force(self) -> tuple[float, float]:
        """The force to cancel (navdata yaw frame, m/s^2, bounded), or zeros if not engaged."""
        if not self.engaged:
            return 0.0, 0.0
        m, cap = self.magnitude, self.config.max_compensation_mps2
        k = min(1.0, cap / m) if m > 0 else 0.0
        return k * self.w[0], k * self.w[1]

    def compensate(self, cmd: CmdVel, yaw: float) -> CmdVel:
        """``cmd`` with the tilt that cancels the estimated force added (body frame at
        ``yaw``, the navdata's), each tilt command then clipped to [-1, 1]."""
        wx, wy = self.force()
        if wx == 0.0 and wy == 0.0:
            return cmd
        w_fwd, w_left = to_body((wx, wy), yaw)
        # forward: pitch* = u_x max_tilt, g tan(pitch) = -w_fwd; left: roll* = -u_y max_tilt,
        # -g tan(roll) / cos(pitch) = -w_left (cos(pitch) ~ 1 at these tilts)
        tilt = self.config.max_tilt_rad
        u_x = math.atan(-w_fwd / _G) / tilt
        u_y = math.atan(-w_left / _G) / tilt
        clip = lambda u: min(1.0, max(-1.0, u))  # noqa: E731
        return CmdVel(clip(cmd.linear_x + u_x), clip(cmd.linear_y + u_y), cmd.linear_z,
                      cmd.angular_z)
