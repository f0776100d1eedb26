"""The AR.Drone's sensors: front camera, navdata (attitude, bottom optical flow, IMU, state) and
the ultrasound altimeter, each with its own rate, noise, bias and latency.

Every message is stamped with its integer-ns *capture* time (the physics tick at which it was
sampled) and *delivered* ``latency`` later, in arrival order. Randomness is seeded per sensor,
so a run is reproducible. Noise models (``docs/sim_drone.md`` §3):

* attitude: true roll/pitch + a constant per-run bias + white noise;
* yaw: true yaw + offset + a random-walk bias (gyro integration drift) + white noise;
* flow velocity: see :class:`BottomFlow` (the drone's own hover estimate, reported as-is);
* altimeter: distance straight down to the first surface (floor or desk top) + white noise,
  NaN when there is no echo within ``altimeter_max_range_m``.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, fields

import numpy as np

from monoexplore.clock import s_to_ns
from monoexplore.drone.interface import SensorMessage
from monoexplore.errors import ConfigError, SensorError
from monoexplore.geometry.camera import CameraModel
from monoexplore.geometry.transforms import camera_pose_world
from monoexplore.geometry.transforms import wrap_angle as wrap_pi  # one definition (issue 12)
from monoexplore.messages import Altimeter, FlightState, Header, Image, Navdata
from monoexplore.sim.interfaces import FrameLost, Renderer, SceneQueries
from monoexplore.sim.vehicle import VehicleState
from monoexplore.world.room import Texture

_PROBABILITIES = ("camera_drop_prob", "flow_dropout_prob_plain")
_RATES = ("camera_rate_hz", "navdata_rate_hz", "altimeter_rate_hz")
_SIGNED = ("yaw_offset_rad",)


@dataclass(frozen=True)
class SensorConfig:
    # front camera
    camera_rate_hz: float = 30.0
    camera_latency_s: float = 0.1
    camera_drop_prob: float = 0.0
    camera_offset_body_m: tuple[float, float, float] = (0.12, 0.0, 0.0)
    camera_pitch_down_rad: float = 0.0  # (issue 15) the mount below level (a Tello: ~12 deg)
    # navdata
    navdata_rate_hz: float = 200.0
    navdata_latency_s: float = 0.03
    attitude_noise_rad: float = math.radians(0.4)
    attitude_bias_rad: float = math.radians(0.2)  # std of the constant per-run bias
    yaw_noise_rad: float = math.radians(0.1)
    yaw_drift_rad_per_sqrt_s: float = 0.003  # random walk: ~1.3 deg after a minute
    yaw_offset_rad: float = 0.0
    flow_noise_mps: float = 0.03  # white, over a textured floor
    flow_bias_mps: float = 0.015  # slowly varying (OU) bias: makes auto-hover drift
    flow_bias_tau_s: float = 2.0
    flow_plain_factor: float = 4.0  # noise and bias multiplied over a `plain` floor
    flow_dropout_prob_plain: float = 0.05  # per flow sample over a `plain` floor
    vz_noise_mps: float = 0.02
    gyro_noise_radps: float = 0.003
    gyro_bias_radps: float = 0.002  # std of the constant per-run bias
    accel_noise_mps2: float = 0.05
    accel_bias_mps2: float = 0.05
    # ultrasound altimeter
    altimeter_rate_hz: float = 25.0
    altimeter_latency_s: float = 0.04
    altimeter_noise_m: float = 0.01
    altimeter_max_range_m: float = 6.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if not all(math.isfinite(v) for v in values):
                raise ConfigError(f"sensors.{f.name} must be finite, got {value}")
            if f.name in _RATES and not value > 0.0:
                raise ConfigError(f"sensors.{f.name} must be positive, got {value}")
            if f.name in _PROBABILITIES and not 0.0 <= value <= 1.0:
                raise ConfigError(f"sensors.{f.name} must be in [0, 1], got {value}")
            if f.name not in _SIGNED and not isinstance(value, tuple) and value < 0.0:
                raise ConfigError(f"sensors.{f.name} must be >= 0, got {value}")
        if len(self.camera_offset_body_m) != 3:
            raise ConfigError("sensors.camera_offset_body_m needs 3 values")


# --- small models, one per equation ------------------------------------------------------------


def world_to_body(
    v: tuple[float, float, float], roll: float, pitch: float, yaw: float
) -> tuple[float, float, float]:
    """``R(roll, pitch, yaw)^T v`` for the ZYX attitude (rotate by -yaw, -pitch, -roll)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    u1, u2, u3 = cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1], v[2]
    w1, w3 = cp * u1 - sp * u3, sp * u1 + cp * u3
    return w1, cr * u2 + sr * w3, -sr * u2 + cr * w3


def euler_rates_to_body(s: VehicleState) -> tuple[float, float, float]:
    """Body angular rates (p, q, r) from ZYX Euler rates."""
    sr, cr = math.sin(s.roll), math.cos(s.roll)
    sp, cp = math.sin(s.pitch), math.cos(s.pitch)
    p = s.roll_rate - sp * s.yaw_rate
    q = cr * s.pitch_rate + sr * cp * s.yaw_rate
    r = -sr * s.pitch_rate + cr * cp * s.yaw_rate
    return p, q, r


def sensor_rng(seed: int, name: str) -> random.Random:
    """An independent, reproducible stream per sensor (string seeds hash deterministically)."""
    return random.Random(f"monoexplore.sim.sensors:{name}:{seed}")


class BottomFlow:
    """The AR.Drone's bottom-camera ground-velocity estimate (forward, left), stepped every
    physics tick. Its auto-hover flies on it and navdata reports it, so hover drift is invisible
    in navdata, as on the real drone. Error: ``f (sigma_b b + sigma_n n)`` with ``b`` a unit OU
    process (time constant ``flow_bias_tau_s``), ``n`` white, ``f = flow_plain_factor`` over a
    ``plain`` floor (else 1); over a plain floor a sample drops out (reads 0, 0) with
    probability ``flow_dropout_prob_plain``."""

    def __init__(self, cfg: SensorConfig, dt_s: float, rng: random.Random) -> None:
        self._cfg, self._rng = cfg, rng
        self._decay = math.exp(-dt_s / cfg.flow_bias_tau_s) if cfg.flow_bias_tau_s > 0 else 0.0
        self._kick = math.sqrt(1.0 - self._decay**2)
        self._bx, self._by = rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0)
        self.estimate: tuple[float, float] = (0.0, 0.0)
        self.valid = True

    def step(self, v_fwd: float, v_left: float, plain: bool) -> tuple[float, float]:
        c, g = self._cfg, self._rng.gauss
        self._bx = self._bx * self._decay + self._kick * g(0.0, 1.0)
        self._by = self._by * self._decay + self._kick * g(0.0, 1.0)
        f = c.flow_plain_factor if plain else 1.0
        self.valid = not (plain and self._rng.random() < c.flow_dropout_prob_plain)
        if self.valid:
            ex = f * (c.flow_bias_mps * self._bx + c.flow_noise_mps * g(0.0, 1.0))
            ey = f * (c.flow_bias_mps * self._by + c.flow_noise_mps * g(0.0, 1.0))
            self.estimate = (v_fwd + ex, v_left + ey)
        else:
            self.estimate = (0.0, 0.0)
        return self.estimate


class Schedule:
    """Capture times ``k / rate`` (ns, no accumulated rounding); due at the first tick after."""

    def __init__(self, rate_hz: float) -> None:
        self._period_s = 1.0 / rate_hz
        self._k = 0
        self.next_ns = 0

    def due(self, now_ns: int) -> bool:
        if now_ns < self.next_ns:
            return False
        while self.next_ns <= now_ns:  # skip missed slots if ticks are coarser than the period
            self._k += 1
            self.next_ns = s_to_ns(self._k * self._period_s)
        return True


@dataclass(frozen=True)
class _PendingImage:
    """A frame handed to a pipelined renderer at capture, collected on arrival."""

    header: Header
    ticket: int


class SensorSuite:
    """Samples every sensor that is due at a physics tick and delivers after the latency.

    ``capture(now_ns, state, ...)`` once per tick (after the dynamics step), ``deliver(now_ns)``
    whenever the caller wants the messages that have arrived by ``now_ns``.
    """

    def __init__(
        self,
        config: SensorConfig,
        scene: SceneQueries,
        renderer: Renderer | None,
        camera: CameraModel,
        physics_dt_s: float,
        seed: int = 0,
    ) -> None:
        self.config = c = config
        self._scene, self._renderer, self._camera = scene, renderer, camera
        self._rng = {n: sensor_rng(seed, n) for n in ("camera", "navdata", "altimeter")}
        self.flow = BottomFlow(c, physics_dt_s, sensor_rng(seed, "flow"))
        g = self._rng["navdata"].gauss
        self._att_bias = (g(0.0, c.attitude_bias_rad), g(0.0, c.attitude_bias_rad))
        self._gyro_bias = tuple(g(0.0, c.gyro_bias_radps) for _ in range(3))
        self._accel_bias = tuple(g(0.0, c.accel_bias_mps2) for _ in range(3))
        self.yaw_bias_rad = 0.0
        self._yaw_walk = c.yaw_drift_rad_per_sqrt_s * math.sqrt(1.0 / c.navdata_rate_hz)
        self._sched = {
            "camera": Schedule(c.camera_rate_hz),
            "navdata": Schedule(c.navdata_rate_hz),
            "altimeter": Schedule(c.altimeter_rate_hz),
        }
        self._latency_ns = {
            "camera": s_to_ns(c.camera_latency_s),
            "navdata": s_to_ns(c.navdata_latency_s),
            "altimeter": s_to_ns(c.altimeter_latency_s),
        }
        self._seq = dict.fromkeys(self._sched, 0)
        self._queue: list[tuple[int, int, SensorMessage]] = []
        self._pushed = 0
        self.altitude_m = math.nan  # last ultrasound reading (navdata repeats it)
        self.floor_plain = False  # texture below, refreshed at the altimeter rate

    # --- scheduling ----------------------------------------------------------------------

    def capture(self, now_ns: int, s: VehicleState, state: FlightState, battery_pct: float) -> None:
        """Sample each sensor that is due at ``now_ns`` from the true state ``s``."""
        if self._sched["altimeter"].due(now_ns):
            self._push("altimeter", self._altimeter(now_ns, s))
        if self._sched["navdata"].due(now_ns):
            self._push("navdata", self._navdata(now_ns, s, state, battery_pct))
        if self._sched["camera"].due(now_ns):
            img = self._image(now_ns, s)
            if img is not None:
                self._push("camera", img)

    def deliver(self, now_ns: int) -> list[SensorMessage]:
        """Messages whose arrival time (stamp + latency) is <= ``now_ns``, in arrival order."""
        out: list[SensorMessage] = []
        q = self._queue
        while q and q[0][0] <= now_ns:
            msg = heapq.heappop(q)[2]
            if isinstance(msg, _PendingImage):
                img = self._collect(msg)
                if img is not None:
                    out.append(img)
            else:
                out.append(msg)
        return out

    def _push(self, name: str, msg: SensorMessage) -> None:
        arrival = msg.header.stamp_ns + self._latency_ns[name]
        heapq.heappush(self._queue, (arrival, self._pushed, msg))
        self._pushed += 1

    def _header(self, name: str, now_ns: int, frame_id: str) -> Header:
        seq = self._seq[name]
        self._seq[name] = seq + 1
        return Header(seq, now_ns, frame_id)

    # --- the sensors ---------------------------------------------------------------------

    def _altimeter(self, now_ns: int, s: VehicleState) -> Altimeter:
        c = self.config
        pos = np.array((s.x, s.y, s.z))
        r = float(self._scene.range_down(pos, c.altimeter_max_range_m))
        self.floor_plain = self._scene.texture_below(pos) is Texture.PLAIN
        if math.isfinite(r):
            r += self._rng["altimeter"].gauss(0.0, c.altimeter_noise_m)
            if not 0.0 <= r <= c.altimeter_max_range_m:
                r = math.nan
        else:
            r = math.nan
        self.altitude_m = r
        return Altimeter(self._header("altimeter", now_ns, "base_link"), r)

    def _navdata(
        self, now_ns: int, s: VehicleState, state: FlightState, battery_pct: float
    ) -> Navdata:
        c, g = self.config, self._rng["navdata"].gauss
        self.yaw_bias_rad += g(0.0, self._yaw_walk)
        yaw = wrap_pi(s.yaw + c.yaw_offset_rad + self.yaw_bias_rad + g(0.0, c.yaw_noise_rad))
        gyro = tuple(
            w + b + g(0.0, c.gyro_noise_radps)
            for w, b in zip(euler_rates_to_body(s), self._gyro_bias, strict=True)
        )
        force = world_to_body((s.ax, s.ay, s.az + 9.81), s.roll, s.pitch, s.yaw)
        accel = tuple(
            f + b + g(0.0, c.accel_noise_mps2) for f, b in zip(force, self._accel_bias, strict=True)
        )
        vx, vy = self.flow.estimate
        return Navdata(
            header=self._header("navdata", now_ns, "base_link"),
            roll_rad=s.roll + self._att_bias[0] + g(0.0, c.attitude_noise_rad),
            pitch_rad=s.pitch + self._att_bias[1] + g(0.0, c.attitude_noise_rad),
            yaw_rad=yaw,
            vx_mps=vx,
            vy_mps=vy,
            vz_mps=s.vz + g(0.0, c.vz_noise_mps),
            altitude_m=self.altitude_m,
            battery_pct=battery_pct,
            state=state,
            gyro_radps=gyro,  # type: ignore[arg-type]
            accel_mps2=accel,  # type: ignore[arg-type]
        )

    def camera_pose(self, s: VehicleState) -> np.ndarray:
        """True ``T_world_cam`` of the front camera for state ``s``."""
        return camera_pose_world(
            np.array((s.x, s.y, s.z)),
            s.roll,
            s.pitch,
            s.yaw,
            np.array(self.config.camera_offset_body_m),
            self.config.camera_pitch_down_rad,
        )

    def _image(self, now_ns: int, s: VehicleState) -> Image | None:
        header = self._header("camera", now_ns, "camera")  # a dropped frame leaves a seq gap
        if self._renderer is None or self._rng["camera"].random() < self.config.camera_drop_prob:
            return None
        submit = getattr(self._renderer, "submit", None)
        if callable(submit):  # a pipelined renderer: collect the frame when it arrives
            return _PendingImage(header, submit(self.camera_pose(s)))  # type: ignore[return-value]
        return self._checked(Image(header, self._renderer.render(self.camera_pose(s))))

    def _collect(self, p: _PendingImage) -> Image | None:
        """The frame of ``p``; None if the renderer lost it (its worker died: a dropped
        frame, as a real camera's, leaving a seq gap)."""
        try:
            data = self._renderer.result(p.ticket)  # type: ignore[union-attr]
        except FrameLost:
            return None
        return self._checked(Image(p.header, data))

    def _checked(self, img: Image) -> Image:
        data, cam = img.data, self._camera
        if data.shape[:2] != (cam.height, cam.width) or data.dtype.name != "uint8":
            raise SensorError(
                f"renderer returned a {data.dtype} image of shape {data.shape}, expected uint8 "
                f"({cam.height}, {cam.width}, 3) for camera '{cam.name}'"
            )
        return img
