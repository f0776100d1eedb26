"""The simulator's own privileged trajectory follower, for scripted flights (dataset recording).

It reads the TRUE state from a :class:`~monoexplore.sim.truth.TruthProbe` and outputs an
ordinary :class:`CmdVel`, so a scripted flight still goes through the drone's inner controller
and dynamics. Control law (``docs/sim_drone.md`` §5), per horizontal axis in the world frame:

    a* = a_ref + drag v_ref + Kp (p_ref - p) + Kd (v_ref - v)        (PD + feed-forward)

rotated into the body frame by the true yaw and turned into tilt commands
``u_x = atan(a*_fwd / g) / θmax``, ``u_y = atan(a*_left / g) / θmax`` (inverse of dynamics D5);
climb ``u_z = (vz_ref + Kz (z_ref - z)) / vz_max``; yaw ``u_yaw = (r_ref + Kyaw wrap(ψ_ref - ψ))
/ r_max``. Reference derivatives come from the caller or from central differences.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from monoexplore.clock import s_to_ns
from monoexplore.drone.interface import Drone, SensorMessage
from monoexplore.errors import ConfigError
from monoexplore.messages import CmdVel
from monoexplore.sim.dynamics import DynamicsConfig, clamp, wrap_pi
from monoexplore.sim.truth import TruthProbe

Reference = Callable[[float], tuple[float, float, float, float]]


@dataclass(frozen=True)
class FollowerConfig:
    kp_xy_per_s2: float = 4.0
    kd_xy_per_s: float = 3.2
    kp_z_per_s: float = 1.5
    kp_yaw_per_s: float = 2.0
    max_accel_mps2: float = 1.8  # keeps the tilt command below saturation
    diff_step_s: float = 0.02  # central-difference step for missing derivatives

    def __post_init__(self) -> None:
        for name in ("kp_xy_per_s2", "kd_xy_per_s", "kp_z_per_s", "kp_yaw_per_s",
                     "max_accel_mps2", "diff_step_s"):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"follower.{name} must be positive, got {value}")


def central_difference(f: Reference, t: float, h: float) -> tuple[float, float, float, float]:
    """``(f(t + h) - f(t - h)) / 2h`` per component, yaw wrapped."""
    a, b = f(t - h), f(t + h)
    d = [(bb - aa) / (2 * h) for aa, bb in zip(a[:3], b[:3], strict=True)]
    return d[0], d[1], d[2], wrap_pi(b[3] - a[3]) / (2 * h)


def tilt_command(
    a_world: tuple[float, float], yaw: float, g: float, max_tilt: float
) -> tuple[float, float]:
    """Inverse of dynamics D5: world acceleration -> normalised ``(u_x, u_y)`` tilt commands."""
    c, s = math.cos(yaw), math.sin(yaw)
    a_fwd = c * a_world[0] + s * a_world[1]
    a_left = -s * a_world[0] + c * a_world[1]
    return math.atan(a_fwd / g) / max_tilt, math.atan(a_left / g) / max_tilt


class TrajectoryFollower:
    """PD + feed-forward tracking of ``reference(t_s) -> (x, y, z, yaw)`` (world frame).

    ``velocity(t_s) -> (vx, vy, vz, yaw_rate)`` is optional (central differences otherwise).
    """

    def __init__(
        self,
        truth: TruthProbe,
        reference: Reference,
        velocity: Reference | None = None,
        config: FollowerConfig | None = None,
        dynamics: DynamicsConfig | None = None,
    ) -> None:
        self.truth, self.reference, self._velocity = truth, reference, velocity
        self.config = config or FollowerConfig()
        self.dynamics = dynamics or DynamicsConfig()

    def reference_velocity(self, t_s: float) -> tuple[float, float, float, float]:
        if self._velocity is not None:
            return self._velocity(t_s)
        return central_difference(self.reference, t_s, self.config.diff_step_s)

    def reference_acceleration(self, t_s: float) -> tuple[float, float]:
        h = self.config.diff_step_s
        a, b = self.reference_velocity(t_s - h), self.reference_velocity(t_s + h)
        return (b[0] - a[0]) / (2 * h), (b[1] - a[1]) / (2 * h)

    def command(self, t_s: float) -> CmdVel:
        """The command that tracks the reference at trajectory time ``t_s``."""
        c, d = self.config, self.dynamics
        xr, yr, zr, yawr = self.reference(t_s)
        vxr, vyr, vzr, rr = self.reference_velocity(t_s)
        axr, ayr = self.reference_acceleration(t_s)
        p, v, yaw = self.truth.position, self.truth.velocity, self.truth.yaw
        ax = axr + d.drag_per_s * vxr + c.kp_xy_per_s2 * (xr - p[0]) + c.kd_xy_per_s * (vxr - v[0])
        ay = ayr + d.drag_per_s * vyr + c.kp_xy_per_s2 * (yr - p[1]) + c.kd_xy_per_s * (vyr - v[1])
        norm = math.hypot(ax, ay)
        if norm > c.max_accel_mps2:
            ax, ay = ax * c.max_accel_mps2 / norm, ay * c.max_accel_mps2 / norm
        ux, uy = tilt_command((ax, ay), yaw, d.gravity_mps2, d.max_tilt_rad)
        uz = (vzr + c.kp_z_per_s * (zr - p[2])) / d.max_climb_mps
        uyaw = (rr + c.kp_yaw_per_s * wrap_pi(yawr - yaw)) / d.max_yaw_rate_radps
        return CmdVel(clamp(ux, 1.0), clamp(uy, 1.0), clamp(uz, 1.0), clamp(uyaw, 1.0))


def fly_reference(
    drone: Drone,
    follower: TrajectoryFollower,
    duration_s: float,
    control_period_s: float = 0.02,
    t0_s: float = 0.0,
) -> list[SensorMessage]:
    """Fly ``follower`` on the drone whose truth it reads, for ``duration_s``
    (trajectory time from ``t0_s``), re-commanding every ``control_period_s``; returns every
    sensor message that arrived, in order."""
    if not (control_period_s > 0 and duration_s >= 0):
        raise ConfigError("fly_reference needs control_period_s > 0 and duration_s >= 0")
    period_ns = s_to_ns(control_period_s)
    steps = round(duration_s / control_period_s)
    out: list[SensorMessage] = []
    for k in range(steps):
        drone.send(follower.command(t0_s + k * control_period_s))
        out.extend(drone.spin(period_ns))
    return out
