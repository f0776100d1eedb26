"""The simulated AR.Drone 2.0: dynamics + sensors behind the :class:`~monoexplore.drone.
interface.Drone` protocol, plus the separate ground-truth probe for evaluation.

One physics tick (``dynamics.physics_dt_s``, 200 Hz): step the dynamics with the held command,
resolve hull contacts, update the bottom-camera flow estimate, capture every sensor that is due
(camera frames are rendered at the true camera pose of that tick), update the truth statistics.
:meth:`SimDrone.spin` runs ticks until the requested time and returns the messages whose arrival
time (capture + latency) has passed, in arrival order. Everything is seeded: one seed, one run.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from monoexplore.clock import SimClock
from monoexplore.drone.interface import SensorMessage
from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.camera import CameraModel, ardrone_front_camera
from monoexplore.messages import CmdVel, FlightState
from monoexplore.sim.battery import BatteryConfig
from monoexplore.sim.collision import resolve_contact
from monoexplore.sim.dynamics import DynamicsConfig, QuadrotorDynamics
from monoexplore.sim.flight_states import FlightEvent
from monoexplore.sim.interfaces import Renderer, SceneQueries
from monoexplore.sim.sensors import SensorConfig, SensorSuite
from monoexplore.sim.truth import TruthProbe, TruthRecorder
from monoexplore.worker_process import kill_now

if TYPE_CHECKING:
    from monoexplore.world.room import Room

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimConfig:
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    camera: CameraModel = field(default_factory=ardrone_front_camera)
    texels_per_m: float = 160.0
    image_noise_std: float = 2.0
    auto_exposure: bool = False
    seed: int = 0
    render_worker: bool = False  # render in a worker process, pipelined (render_process.py)

    def __post_init__(self) -> None:
        """Sensor rates must not exceed the physics rate (checked once, at start-up)."""
        physics_hz = 1.0 / self.dynamics.physics_dt_s
        s = self.sensors
        for name in ("camera_rate_hz", "navdata_rate_hz", "altimeter_rate_hz"):
            if getattr(s, name) > physics_hz * (1 + 1e-9):
                raise ConfigError(
                    f"sensors.{name} = {getattr(s, name)} Hz exceeds the physics rate "
                    f"{physics_hz:g} Hz (dynamics.physics_dt_s = {self.dynamics.physics_dt_s})"
                )
        if not (math.isfinite(self.texels_per_m) and self.texels_per_m > 0):
            raise ConfigError(f"texels_per_m must be positive, got {self.texels_per_m}")
        if not self.image_noise_std >= 0:
            raise ConfigError(f"image_noise_std must be >= 0, got {self.image_noise_std}")


class SimDrone:
    """A simulated AR.Drone 2.0 in a scene. Implements the ``Drone`` protocol; ``truth`` is the
    evaluation-only ground truth (not part of the protocol)."""

    def __init__(
        self,
        scene: SceneQueries,
        renderer: Renderer | None,
        start_xy: tuple[float, float] = (0.0, 0.0),
        start_yaw: float = 0.0,
        config: SimConfig | None = None,
        clock: SimClock | None = None,
    ) -> None:
        self.config = cfg = config or SimConfig()
        self._clock = clock or SimClock()
        self._scene = scene
        self._dt_ns = cfg.dynamics.physics_dt_ns
        start = (float(start_xy[0]), float(start_xy[1]), cfg.dynamics.hull_half_height_m)
        self._dyn = QuadrotorDynamics(cfg.dynamics, cfg.battery, start, start_yaw, cfg.seed)
        self._settle_on_ground()
        self._sensors = SensorSuite(
            cfg.sensors, scene, renderer, cfg.camera, cfg.dynamics.physics_dt_s, cfg.seed
        )
        self._recorder = TruthRecorder(scene.clearance, self._dt_ns)
        self._truth = TruthProbe(self._dyn, self._recorder, cfg.sensors.camera_offset_body_m,
                                 self._clock, cfg.sensors.camera_pitch_down_rad)  # fmt: skip
        self._renderer = renderer
        self._cmd = CmdVel()
        self._tick_ns = self._clock.now_ns()

    def _settle_on_ground(self) -> None:
        """Push the resting hull out of whatever the scene says it penetrates at the start."""
        s = self._dyn.state
        for _ in range(4):
            contacts = self._scene.hull_contacts(np.array((s.x, s.y, s.z)), s.yaw)
            if not contacts:
                break
            for c in contacts:
                resolve_contact(s, c)
        s.vx = s.vy = s.vz = 0.0

    # --- the Drone protocol ----------------------------------------------------------------

    @property
    def clock(self) -> SimClock:
        return self._clock

    @property
    def camera(self) -> CameraModel:
        return self.config.camera

    def takeoff(self) -> None:
        self._dyn.request(FlightEvent.TAKEOFF)

    def land(self) -> None:
        self._dyn.request(FlightEvent.LAND)

    def emergency(self) -> None:
        self._dyn.request(FlightEvent.EMERGENCY)

    def send(self, cmd: CmdVel) -> None:
        """Hold ``cmd`` (clipped to [-1, 1]); a non-finite command is rejected -> hover."""
        if not isinstance(cmd, CmdVel):
            raise MonoexploreError(f"send() needs a CmdVel, got {type(cmd).__name__}")
        values = (cmd.linear_x, cmd.linear_y, cmd.linear_z, cmd.angular_z)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            log.warning("rejected non-finite command %s: hovering instead", cmd)
            self._cmd = CmdVel()
            return
        self._cmd = cmd.clipped()

    def spin(self, duration_ns: int) -> list[SensorMessage]:
        if isinstance(duration_ns, bool) or not isinstance(duration_ns, int | np.integer):
            raise MonoexploreError(f"spin() needs integer nanoseconds, got {duration_ns!r}")
        if duration_ns < 0:
            raise MonoexploreError(f"spin() duration must be >= 0 ns, got {duration_ns}")
        target = self._clock.now_ns() + int(duration_ns)
        while self._tick_ns + self._dt_ns <= target:
            self._tick()
        self._clock.set_ns(target)
        return self._sensors.deliver(target)

    # --- physical faults (issue 14; not part of the Drone protocol) ------------------------

    def set_wind(self, ax_mps2: float, ay_mps2: float) -> None:
        """A horizontal force per unit mass on the hull, map frame (m/s^2 = N/kg), until the
        next call: a gust or a steady drift. The AR.Drone's own hover counters it only
        through its optical flow, as a real one does."""
        if not (math.isfinite(ax_mps2) and math.isfinite(ay_mps2)):
            raise MonoexploreError(f"set_wind needs finite values, got ({ax_mps2}, {ay_mps2})")
        self._dyn.wind_accel = (float(ax_mps2), float(ay_mps2))

    def kill_render_worker(self) -> None:
        """SIGKILL the render worker process (issue 14 fault injection); the renderer
        starts another on its next frame. A clear error if rendering is in-process."""
        if not kill_now(getattr(self._renderer, "pid", None)):
            raise MonoexploreError("no render worker to kill: this simulator renders in-process")

    def worker_status(self) -> list[dict[str, object]]:
        """The render worker's deaths and restarts (empty: rendering in-process)."""
        status = getattr(self._renderer, "status", None)
        return [status()] if callable(status) else []

    # --- evaluation only -------------------------------------------------------------------

    @property
    def truth(self) -> TruthProbe:
        """Ground truth for evaluation and dataset recording. Never hand it to the autonomy
        stack."""
        return self._truth

    def close(self) -> None:
        """Free the renderer's resources (OpenGL context), if it has any. Idempotent."""
        close = getattr(self._renderer, "close", None)
        if callable(close):
            close()

    # --- one physics tick ------------------------------------------------------------------

    def _tick(self) -> None:
        dyn, s = self._dyn, self._dyn.state
        ground = None
        if dyn.flight_state is FlightState.TAKING_OFF:
            ground = self._scene.range_down(np.array((s.x, s.y, s.z)))
        previous = (s.x, s.y, s.z)
        dyn.step(self._cmd, ground, self._sensors.flow.estimate)
        self._tick_ns += self._dt_ns
        events = []
        if not dyn.resting:
            contacts = self._scene.hull_contacts(np.array((s.x, s.y, s.z)), s.yaw)
            events = dyn.apply_contacts(contacts, self._tick_ns)
        for e in events:
            log.info("collision with %s at %.2f m/s%s", e.surface, e.impact_speed_mps,
                     " (crash)" if e.crash else "")  # fmt: skip
        v_fwd, v_left = s.body_velocity()
        self._sensors.flow.step(v_fwd, v_left, self._sensors.floor_plain)
        self._sensors.capture(self._tick_ns, s, dyn.flight_state, dyn.battery.pct)
        self._recorder.update(self._tick_ns, s, previous, dyn.flight_state, events)


class SimFaultHooks:
    """(issue 14) What fault injection may do to the simulator, and nothing else: blow on
    the hull, kill the render worker, read the workers' fates. Handed to the fault injector
    beside the mission's ``DroneHandle`` -- never the simulator itself (its truth)."""

    __slots__ = ("__sim",)

    def __init__(self, sim: SimDrone) -> None:
        self.__sim = sim

    def set_wind(self, ax_mps2: float, ay_mps2: float) -> None:
        self.__sim.set_wind(ax_mps2, ay_mps2)

    def kill_render_worker(self) -> None:
        self.__sim.kill_render_worker()

    def worker_status(self) -> list[dict[str, object]]:
        return self.__sim.worker_status()


def make_sim_drone(
    room_spec_or_room: Room | str | Path,
    seed: int | None = None,
    config: SimConfig | None = None,
) -> SimDrone:
    """A :class:`SimDrone` in a MuJoCo room: a ``Room``, a built-in room name or a YAML path.

    ``seed`` (if given) replaces ``config.seed``; it seeds dynamics, sensors and image noise.
    """
    from monoexplore.sim.render import MujocoRenderer
    from monoexplore.sim.render_process import ProcessRenderer, RenderSpec
    from monoexplore.sim.scene import RoomScene
    from monoexplore.world import load_room
    from monoexplore.world.room import Room

    cfg = config or SimConfig()
    if seed is not None:
        cfg = dataclasses.replace(cfg, seed=int(seed))
    room = (
        room_spec_or_room if isinstance(room_spec_or_room, Room) else load_room(room_spec_or_room)
    )
    scene = RoomScene(room, texels_per_m=cfg.texels_per_m)
    renderer: MujocoRenderer | ProcessRenderer
    if cfg.render_worker:
        renderer = ProcessRenderer(RenderSpec(
            room, cfg.camera, cfg.texels_per_m, cfg.image_noise_std, cfg.auto_exposure, cfg.seed))
    else:
        renderer = MujocoRenderer(
            scene, cfg.camera, noise_std=cfg.image_noise_std, auto_exposure=cfg.auto_exposure,
            seed=cfg.seed,
        )  # fmt: skip
    return SimDrone(scene, renderer, room.start.position, room.start.yaw, cfg)
