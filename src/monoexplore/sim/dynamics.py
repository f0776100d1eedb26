"""AR.Drone 2.0-like flight dynamics and the drone's own inner controller, stepped at 200 Hz.

The model is tum_ardrone's command-driven motion model (REFERENCES.md: "these constants also
make it a simple simulator") written as first-order responses with explicit time constants
(equations D1-D7 in ``docs/sim_drone.md``):

* D2 ``CmdVel`` -> set-points: ``pitch* = u_x θmax`` (nose down = forward), ``roll* = -u_y θmax``
  (left), ``vz* = u_z vz_max``, ``r* = u_yaw r_max`` (counter-clockwise positive);
* D3 auto-hover (all-zero command): tilt against the drone's own, noisy, bottom-camera
  velocity estimate, ``pitch* = -k v_fwd``, ``roll* = k v_left``;
* D1 attitude, yaw rate and climb rate follow their set-points as first-order lags;
* D5 horizontal acceleration from the tilted thrust that balances gravity (``g tan θ``),
  rotated by yaw, minus linear drag, plus D6 an Ornstein-Uhlenbeck disturbance (air drift).

Hot path: scalar ``math`` on floats in a slotted :class:`VehicleState` (no small NumPy arrays).
"""

from __future__ import annotations

import logging
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

from monoexplore.clock import s_to_ns
from monoexplore.errors import ConfigError
from monoexplore.geometry.transforms import wrap_angle as wrap_pi  # one definition (issue 12)
from monoexplore.messages import CmdVel, FlightState
from monoexplore.sim.battery import Battery, BatteryConfig
from monoexplore.sim.collision import CollisionEvent, ContactTracker, Touch, resolve_contact
from monoexplore.sim.flight_states import (
    MOTORS_ON,
    SUPPORT_EXPECTED,
    FlightEvent,
    next_flight_state,
)
from monoexplore.sim.interfaces import Contact
from monoexplore.sim.vehicle import VehicleState

log = logging.getLogger(__name__)

_S = FlightState


_POSITIVE_FIELDS = (
    "physics_dt_s", "gravity_mps2", "max_tilt_rad", "max_climb_mps", "max_yaw_rate_radps",
    "tau_attitude_s", "tau_yaw_rate_s", "tau_climb_s", "disturbance_tau_s", "takeoff_height_m",
    "takeoff_tolerance_m", "takeoff_settled_mps", "takeoff_gain_per_s", "landing_speed_mps",
    "hull_radius_m", "hull_half_height_m", "crash_speed_mps",
)  # fmt: skip
_NON_NEGATIVE_FIELDS = (
    "drag_per_s",
    "disturbance_accel_mps2",
    "hover_velocity_gain_rad_per_mps",
    "contact_release_s",
)


@dataclass(frozen=True)
class DynamicsConfig:
    physics_dt_s: float = 0.005
    gravity_mps2: float = 9.81
    max_tilt_rad: float = math.radians(12.0)
    max_climb_mps: float = 0.7
    max_yaw_rate_radps: float = math.radians(100.0)
    tau_attitude_s: float = 0.1  # tum_ardrone c3 = 10 /s
    tau_yaw_rate_s: float = 0.1  # tum_ardrone c5 = 10 /s
    tau_climb_s: float = 0.5  # tum_ardrone c7 = 1.4 /s (0.7 s) - 2.0 /s: snappier take-off
    drag_per_s: float = 0.58  # tum_ardrone c1: top speed g tan(12 deg) / 0.58 = 3.6 m/s
    disturbance_accel_mps2: float = 0.03  # stationary std of the OU drift, per axis
    disturbance_tau_s: float = 5.0
    hover_velocity_gain_rad_per_mps: float = 0.3
    takeoff_height_m: float = 1.0  # ultrasound range at which take-off ends
    takeoff_tolerance_m: float = 0.05
    takeoff_settled_mps: float = 0.05  # |vz| below this to end the take-off
    takeoff_gain_per_s: float = 1.5
    landing_speed_mps: float = 0.5
    hull_radius_m: float = 0.26
    hull_half_height_m: float = 0.06
    crash_speed_mps: float = 1.0
    contact_release_s: float = 0.1

    def __post_init__(self) -> None:
        for name in _POSITIVE_FIELDS:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"dynamics.{name} must be a positive number, got {value}")
        for name in _NON_NEGATIVE_FIELDS:
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"dynamics.{name} must be >= 0, got {getattr(self, name)}")
        if self.max_tilt_rad >= math.radians(45.0):
            raise ConfigError(f"dynamics.max_tilt_rad must be < 45 deg, got {self.max_tilt_rad}")
        if self.physics_dt_s > 0.02:
            raise ConfigError(f"dynamics.physics_dt_s must be <= 0.02 s, got {self.physics_dt_s}")
        if self.takeoff_height_m <= self.hull_half_height_m:
            raise ConfigError("dynamics.takeoff_height_m must exceed hull_half_height_m")

    @property
    def physics_dt_ns(self) -> int:
        return s_to_ns(self.physics_dt_s)


# --- the model, one function per equation --------------------------------------------------------


def clamp(value: float, limit: float) -> float:
    return -limit if value < -limit else (limit if value > limit else value)


def first_order_gain(dt_s: float, tau_s: float) -> float:
    """D1: exact step of ``x' = (u - x) / tau``: ``x += (1 - exp(-dt / tau)) (u - x)``."""
    return 1.0 - math.exp(-dt_s / tau_s)


def command_setpoints(cmd: CmdVel, cfg: DynamicsConfig) -> tuple[float, float, float, float]:
    """D2: a clipped command to ``(roll*, pitch*, vz*, yaw_rate*)``."""
    return (
        -cmd.linear_y * cfg.max_tilt_rad,
        cmd.linear_x * cfg.max_tilt_rad,
        cmd.linear_z * cfg.max_climb_mps,
        cmd.angular_z * cfg.max_yaw_rate_radps,
    )


def hover_setpoints(v_fwd: float, v_left: float, cfg: DynamicsConfig) -> tuple[float, float]:
    """D3: auto-hover tilts against the estimated body velocity: ``(roll*, pitch*)``."""
    k, lim = cfg.hover_velocity_gain_rad_per_mps, cfg.max_tilt_rad
    return clamp(k * v_left, lim), clamp(-k * v_fwd, lim)


def takeoff_climb_setpoint(range_m: float, vz: float, cfg: DynamicsConfig) -> float:
    """D4: climb on the ultrasound to the take-off height, leading the climb lag:
    ``vz* = clip(k (h* - h - tau_climb vz), vz_max)`` (critically damped for k tau ~ 3)."""
    err = cfg.takeoff_height_m - range_m - cfg.tau_climb_s * vz
    return clamp(cfg.takeoff_gain_per_s * err, cfg.max_climb_mps)


def tilt_acceleration(roll: float, pitch: float, yaw: float, g: float) -> tuple[float, float]:
    """D5: horizontal world acceleration of a thrust that holds altitude (``T = g / cos r cos p``):
    body ``(g tan p, -g tan r / cos p)`` rotated by yaw."""
    a_fwd = g * math.tan(pitch)
    a_left = -g * math.tan(roll) / math.cos(pitch)
    c, s = math.cos(yaw), math.sin(yaw)
    return c * a_fwd - s * a_left, s * a_fwd + c * a_left


def ou_step(x: float, decay: float, kick_std: float, gauss: float) -> float:
    """D6: exact Ornstein-Uhlenbeck step, ``x e^{-dt/tau} + sigma sqrt(1 - e^{-2dt/tau}) N``."""
    return x * decay + kick_std * gauss


class QuadrotorDynamics:
    """The drone's body, firmware controller, flight-state machine and battery.

    Call :meth:`step` once per physics step with the held command, then
    :meth:`apply_contacts` with the scene's contacts at the new position.
    """

    def __init__(
        self,
        config: DynamicsConfig | None = None,
        battery: BatteryConfig | None = None,
        position: tuple[float, float, float] = (0.0, 0.0, 0.06),
        yaw: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.config = c = config or DynamicsConfig()
        x, y, z = (float(v) for v in position)
        self.state = VehicleState(x=x, y=y, z=z, yaw=wrap_pi(float(yaw)))
        self.flight_state = FlightState.LANDED
        self.battery = Battery(battery or BatteryConfig())
        self.resting = True  # on a surface with motors off: nothing moves, contacts not needed
        self._rng = random.Random(seed)
        dt = c.physics_dt_s
        self._k_att = first_order_gain(dt, c.tau_attitude_s)
        self._k_yaw = first_order_gain(dt, c.tau_yaw_rate_s)
        self._k_climb = first_order_gain(dt, c.tau_climb_s)
        self._ou_decay = math.exp(-dt / c.disturbance_tau_s)
        self._ou_kick = c.disturbance_accel_mps2 * math.sqrt(1.0 - self._ou_decay**2)
        self._tracker = ContactTracker(c.contact_release_s)
        # (issue 14) a horizontal force per unit mass on the hull (map frame, m/s^2): wind,
        # set by fault injection (``SimDrone.set_wind``); acts while the motors are on
        self.wind_accel = (0.0, 0.0)

    # --- flight-state machine --------------------------------------------------------------

    def request(self, event: FlightEvent) -> bool:
        """A user request (take off / land / emergency); illegal ones are refused and logged."""
        if event is FlightEvent.TAKEOFF and self.battery.empty:
            log.warning("take-off refused: battery at %.1f %%", self.battery.pct)
            return False
        if next_flight_state(self.flight_state, event) is None:
            log.warning("%s refused in state %s", event.value, self.flight_state.name)
            return False
        self._fire(event)
        return True

    def _fire(self, event: FlightEvent) -> None:
        nxt = next_flight_state(self.flight_state, event)
        if nxt is None:
            return
        self.flight_state = nxt
        if nxt in MOTORS_ON:
            self.resting = False
        elif nxt is _S.LANDED:
            self._come_to_rest()

    def _come_to_rest(self) -> None:
        s = self.state
        s.vx = s.vy = s.vz = s.ax = s.ay = s.az = 0.0
        s.roll = s.pitch = s.roll_rate = s.pitch_rate = s.yaw_rate = 0.0
        self.resting = True

    # --- one physics step ------------------------------------------------------------------

    def step(
        self,
        cmd: CmdVel,
        ground_range_m: float | None = None,
        flow_body: tuple[float, float] | None = None,
    ) -> None:
        """Advance ``physics_dt_s``. ``cmd`` must already be clipped and finite.

        ``ground_range_m``: the ultrasound range (used while taking off; ``None``/NaN = height
        above z = 0). ``flow_body``: the drone's own bottom-camera velocity estimate (forward,
        left) used by auto-hover; ``None`` = perfect.
        """
        fs = self.flight_state
        if fs in MOTORS_ON:
            self._fly(cmd, ground_range_m, flow_body)
        elif not self.resting:
            self._fall()
        c, s = self.config, self.state
        effort = math.hypot(s.roll, s.pitch) / c.max_tilt_rad + max(s.vz, 0.0) / c.max_climb_mps
        self.battery.step(c.physics_dt_s, fs in MOTORS_ON, effort)
        if self.battery.empty and fs in (_S.TAKING_OFF, _S.HOVERING, _S.FLYING):
            log.warning("battery empty (%.1f %%): forced landing", self.battery.pct)
            self._fire(FlightEvent.BATTERY_EMPTY)

    def _setpoints(
        self, cmd: CmdVel, ground_range_m: float | None, flow_body: tuple[float, float] | None
    ) -> tuple[float, float, float, float]:
        c, fs = self.config, self.flight_state
        if fs in (_S.HOVERING, _S.FLYING):
            hover = cmd.is_hover()
            if hover != (fs is _S.HOVERING):
                self._fire(FlightEvent.HOVER if hover else FlightEvent.MOVE)
            if not hover:
                return command_setpoints(cmd, c)
        v_fwd, v_left = flow_body if flow_body is not None else self.state.body_velocity()
        roll_sp, pitch_sp = hover_setpoints(v_fwd, v_left, c)
        climb_sp = 0.0
        if fs is _S.TAKING_OFF:
            h = ground_range_m
            if h is None or not math.isfinite(h):
                h = self.state.z
            climb_sp = takeoff_climb_setpoint(h, self.state.vz, c)
            settled = abs(self.state.vz) < c.takeoff_settled_mps
            if settled and abs(c.takeoff_height_m - h) < c.takeoff_tolerance_m:
                self._fire(FlightEvent.CLIMB_DONE)
        elif fs is _S.LANDING:
            climb_sp = -c.landing_speed_mps
        return roll_sp, pitch_sp, climb_sp, 0.0

    def _fly(
        self, cmd: CmdVel, ground_range_m: float | None, flow_body: tuple[float, float] | None
    ) -> None:
        """D1-D7 with the motors on."""
        c, s = self.config, self.state
        dt = c.physics_dt_s
        roll_sp, pitch_sp, climb_sp, yaw_rate_sp = self._setpoints(cmd, ground_range_m, flow_body)
        roll0, pitch0, vz0 = s.roll, s.pitch, s.vz
        s.roll += self._k_att * (roll_sp - s.roll)
        s.pitch += self._k_att * (pitch_sp - s.pitch)
        s.yaw_rate += self._k_yaw * (yaw_rate_sp - s.yaw_rate)
        s.roll_rate, s.pitch_rate = (s.roll - roll0) / dt, (s.pitch - pitch0) / dt
        gauss = self._rng.gauss
        s.dist_x = ou_step(s.dist_x, self._ou_decay, self._ou_kick, gauss(0.0, 1.0))
        s.dist_y = ou_step(s.dist_y, self._ou_decay, self._ou_kick, gauss(0.0, 1.0))
        tx, ty = tilt_acceleration(s.roll, s.pitch, s.yaw, c.gravity_mps2)
        wx, wy = self.wind_accel
        s.ax = tx - c.drag_per_s * s.vx + s.dist_x + wx
        s.ay = ty - c.drag_per_s * s.vy + s.dist_y + wy
        s.vz += self._k_climb * (climb_sp - s.vz)
        s.az = (s.vz - vz0) / dt
        self._integrate(dt)

    def _fall(self) -> None:
        """Motors off (emergency, crash): gravity and drag only, attitude frozen."""
        c, s = self.config, self.state
        s.ax, s.ay, s.az = -c.drag_per_s * s.vx, -c.drag_per_s * s.vy, -c.gravity_mps2
        s.vz += s.az * c.physics_dt_s
        s.roll_rate = s.pitch_rate = s.yaw_rate = 0.0
        self._integrate(c.physics_dt_s)

    def _integrate(self, dt: float) -> None:
        """D7: semi-implicit Euler (vz already updated by its own law)."""
        s = self.state
        s.vx += s.ax * dt
        s.vy += s.ay * dt
        s.x += s.vx * dt
        s.y += s.vy * dt
        s.z += s.vz * dt
        s.yaw = wrap_pi(s.yaw + s.yaw_rate * dt)

    # --- contacts --------------------------------------------------------------------------

    def apply_contacts(self, contacts: Sequence[Contact], stamp_ns: int) -> list[CollisionEvent]:
        """Resolve the hull's contacts; return the new collision events (rising edges).

        A surface below while landed / taking off / landing is expected, not a collision. An
        impact faster than ``crash_speed_mps`` with the motors on is a crash. Touching something
        below ends a landing or an emergency fall (-> LANDED) and a crash's fall (at rest).
        """
        if self.resting or not contacts:
            return []
        fs = self.flight_state
        touches = [resolve_contact(self.state, ct) for ct in contacts]
        fresh = self._tracker.new_touches(touches, stamp_ns)
        if fs is _S.CRASHED:
            counted: list[Touch] = []
        else:
            counted = [t for t in touches if not (t.is_support and fs in SUPPORT_EXPECTED)]
        hard = fs in MOTORS_ON and any(
            t.impact_speed_mps > self.config.crash_speed_mps for t in counted
        )
        counted_ids = {id(t) for t in counted}
        events = [
            CollisionEvent(stamp_ns, t.surface, t.impact_speed_mps, hard)
            for t in fresh
            if id(t) in counted_ids
        ]
        if hard:
            log.warning("crash: impact %.2f m/s", max(t.impact_speed_mps for t in counted))
            self._fire(FlightEvent.CRASH)
        if any(t.is_support for t in touches):
            if self.flight_state in (_S.LANDING, _S.EMERGENCY):
                self._fire(FlightEvent.TOUCHDOWN)
            elif self.flight_state is _S.CRASHED and fs is _S.CRASHED:
                self._come_to_rest()
        return events
