"""The backend registry: a drone by name, with its declared capabilities and (simulator only)
the evaluation-only ground truth kept apart from the ``Drone`` the mission receives."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from monoexplore.clock import Clock
from monoexplore.drone.interface import Drone, SensorMessage
from monoexplore.errors import ConfigError
from monoexplore.geometry.camera import CameraModel
from monoexplore.messages import CmdVel


@dataclass(frozen=True, slots=True)
class DroneCapabilities:
    """What a backend says about itself (rates in Hz, times in seconds, ranges in metres)."""

    name: str
    camera_rate_hz: float
    camera_latency_s: float
    navdata_rate_hz: float
    navdata_has_velocity: bool
    altimeter_rate_hz: float
    altimeter_max_range_m: float
    control_delay_s: float
    simulated: bool
    #: (issue 15) the front camera's mount as the maker builds it: offset from the body
    #: centre (body frame, m) and pitch below level (rad); a run config's ``camera_mount``
    #: with ``source: config`` replaces it with a measured one
    camera_offset_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_pitch_down_rad: float = 0.0
    #: (issue 14) the tilt a unit roll/pitch command asks of the drone's attitude loop (the
    #: AR.Drone's ``euler_angle_max``, 12 deg indoors), or None where sticks are not tilt
    #: set-points (a Tello's fly its own velocity loop): the disturbance observer's
    #: compensation needs it and is off without it
    tilt_per_command_rad: float | None = None

    def __post_init__(self) -> None:
        for f in ("camera_rate_hz", "navdata_rate_hz", "altimeter_rate_hz",
                  "altimeter_max_range_m"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"capabilities.{f} must be a positive number, got {v}")
        for f in ("camera_latency_s", "control_delay_s"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"capabilities.{f} must be >= 0, got {v}")


class DroneHandle:
    """Exactly the ``Drone`` protocol (plus ``close``), forwarded to a backend's drone. The
    mission gets this, never the backend object, so a node cannot reach anything else the
    backend has (the simulator's ground truth, its renderer, its physics)."""

    __slots__ = ("__target",)

    def __init__(self, target: Drone) -> None:
        self.__target = target

    @property
    def clock(self) -> Clock:
        return self.__target.clock

    @property
    def camera(self) -> CameraModel:
        return self.__target.camera

    def takeoff(self) -> None:
        self.__target.takeoff()

    def land(self) -> None:
        self.__target.land()

    def emergency(self) -> None:
        self.__target.emergency()

    def send(self, cmd: CmdVel) -> None:
        self.__target.send(cmd)

    def spin(self, duration_ns: int) -> list[SensorMessage]:
        return self.__target.spin(duration_ns)

    def close(self) -> None:
        close = getattr(self.__target, "close", None)
        if callable(close):
            close()

    def link_events(self) -> list[tuple[int, str]]:
        """(issue 15) what a hardware link reported since the last call (``link_lost``,
        ``link_lost_landing``, ``link_back``, ``takeoff_failed``...) as (clock ns, name);
        the simulator has no link: always empty."""
        drain = getattr(self.__target, "link_events", None)
        return list(drain()) if callable(drain) else []


@dataclass(frozen=True)
class Backend:
    """``drone``: what the mission flies; ``truth``: the evaluation's ground-truth probe
    (``None`` for hardware; hand it to evaluation only); ``capabilities``: declared."""

    drone: DroneHandle
    truth: Any | None
    capabilities: DroneCapabilities
    #: (issue 14) the simulator's fault hooks (``set_wind``, ``kill_render_worker``,
    #: ``worker_status``) for fault injection only; None for hardware
    fault_hooks: Any | None = None
    #: (issue 15) a hardware link's measurements for ``drone check`` (``round_trip_ms``,
    #: ``counters``, ``decode_ms``); None for the simulator
    diagnostics: Any | None = None

    def close(self) -> None:
        self.drone.close()


def _open_sim(host: str | None, room: object, seed: int, options: Mapping[str, Any]) -> Backend:
    from monoexplore.sim.drone import SimConfig, SimFaultHooks, make_sim_drone

    if host is not None:
        raise ConfigError(f"--drone sim takes no host (got 'sim:{host}')")
    cfg = options.get("sim_config") or SimConfig(
        render_worker=bool(options.get("render_worker", False)))
    sim = make_sim_drone(room, seed=seed, config=cfg)  # type: ignore[arg-type]
    s = cfg.sensors
    caps = DroneCapabilities(
        name="sim", camera_rate_hz=s.camera_rate_hz, camera_latency_s=s.camera_latency_s,
        navdata_rate_hz=s.navdata_rate_hz, navdata_has_velocity=True,
        altimeter_rate_hz=s.altimeter_rate_hz, altimeter_max_range_m=s.altimeter_max_range_m,
        control_delay_s=0.0, simulated=True, camera_offset_body_m=s.camera_offset_body_m,
        camera_pitch_down_rad=s.camera_pitch_down_rad,
        tilt_per_command_rad=cfg.dynamics.max_tilt_rad)
    return Backend(DroneHandle(sim), sim.truth, caps, SimFaultHooks(sim))


#: (issue 15) the Tello's camera: in the nose, pitched down ~12 deg (HARDWARE.md); the 5 cm
#: ahead of the centre is the body's half length, not a measurement -- measure yours
TELLO_CAMERA_OFFSET_M = (0.05, 0.0, 0.0)
TELLO_CAMERA_PITCH_DOWN_RAD = math.radians(12.0)
#: the AR.Drone 2.0's front camera: level, 12 cm ahead (the simulator's model of it)
ARDRONE_CAMERA_OFFSET_M = (0.12, 0.0, 0.0)


def tello_capabilities(camera_latency_s: float = 0.1) -> DroneCapabilities:
    """A Tello as its SDK describes it: state ~10 Hz with velocities (dm/s), a ToF height
    sensor (read from the state string: same rate; no echo above ~8 m *check*), 30 fps video,
    sticks applied by the drone's own controller, the camera pitched down ~12 deg."""
    return DroneCapabilities(
        name="tello", camera_rate_hz=30.0, camera_latency_s=camera_latency_s,
        navdata_rate_hz=10.0, navdata_has_velocity=True, altimeter_rate_hz=10.0,
        altimeter_max_range_m=8.0, control_delay_s=0.05, simulated=False,
        camera_offset_body_m=TELLO_CAMERA_OFFSET_M,
        camera_pitch_down_rad=TELLO_CAMERA_PITCH_DOWN_RAD)


def _open_tello(host: str | None, room: object, seed: int,
                options: Mapping[str, Any]) -> Backend:
    """A Tello at ``host`` (default its own 192.168.10.1). ``room`` and ``seed`` mean nothing
    to hardware. Options: ``tello_config`` (a ``TelloConfig``: ports, stick scale, link-loss
    times), ``camera`` (a ``CameraModel`` overriding the Tello's default calibration)."""
    from monoexplore.backends.tello.drone import TelloConfig, TelloDiagnostics, TelloDrone

    cfg = options.get("tello_config") or TelloConfig()
    drone = TelloDrone(host or "192.168.10.1", cfg, camera=options.get("camera"))
    return Backend(DroneHandle(drone), None, tello_capabilities(cfg.camera_latency_s), None,
                   TelloDiagnostics(drone))


def ardrone_capabilities(full_navdata: bool = True,
                         camera_latency_s: float = 0.075) -> DroneCapabilities:
    """An AR.Drone 2.0: navdata 200 Hz (15 Hz in demo mode) with optical-flow velocities and
    the ultrasound altitude in the same packets, 30 fps front camera; tum_ardrone's delays
    (video 75 ms, control 100 ms)."""
    rate = 200.0 if full_navdata else 15.0
    return DroneCapabilities(
        name="ardrone", camera_rate_hz=30.0, camera_latency_s=camera_latency_s,
        navdata_rate_hz=rate, navdata_has_velocity=True, altimeter_rate_hz=rate,
        altimeter_max_range_m=6.0, control_delay_s=0.1, simulated=False,
        camera_offset_body_m=ARDRONE_CAMERA_OFFSET_M,
        tilt_per_command_rad=math.radians(12.0))  # euler_angle_max indoors (HARDWARE.md)


def _open_ardrone(host: str | None, room: object, seed: int,
                  options: Mapping[str, Any]) -> Backend:
    """An AR.Drone 2.0 at ``host`` (default its own 192.168.1.1). Options: ``ardrone_config``
    (an ``ArdroneConfig``: ports, navdata mode, latencies), ``camera``."""
    from monoexplore.backends.ardrone.drone import ArdroneConfig, ArdroneDiagnostics, ArdroneDrone

    cfg = options.get("ardrone_config") or ArdroneConfig()
    drone = ArdroneDrone(host or "192.168.1.1", cfg, camera=options.get("camera"))
    return Backend(DroneHandle(drone), None,
                   ardrone_capabilities(cfg.full_navdata, cfg.camera_latency_s), None,
                   ArdroneDiagnostics(drone))


Opener = Callable[[str | None, object, int, Mapping[str, Any]], Backend]
#: backend name -> opener; hardware backends (issue 15) register here
BACKENDS: Mapping[str, Opener] = MappingProxyType({"sim": _open_sim, "tello": _open_tello,
                                                   "ardrone": _open_ardrone})


def parse_drone_spec(spec: str) -> tuple[str, str | None]:
    """``"name"`` or ``"name:HOST"`` -> (name, host); an unknown name is a ConfigError."""
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"--drone needs a backend name ({', '.join(BACKENDS)}), got {spec!r}")
    name, _, host = spec.strip().partition(":")
    if name not in BACKENDS:
        raise ConfigError(f"--drone {spec!r}: unknown backend {name!r} "
                          f"(known: {', '.join(sorted(BACKENDS))})")
    return name, (host or None)


def open_backend(spec: str, room: object, seed: int, **options: Any) -> Backend:
    """Open the backend ``spec`` (``sim`` | ``name:HOST``) for ``room`` (the simulator's world;
    ignored by hardware) and ``seed``. Options: ``render_worker`` (sim), ``sim_config``."""
    name, host = parse_drone_spec(spec)
    return BACKENDS[name](host, room, int(seed), options)
