"""One frozen config tree for a mission: the cores' configs plus the mission's own parameters.

Load from a mapping with :func:`monoexplore.config.from_mapping` (unknown keys and bad values
raise ``ConfigError`` naming the dotted field). The fusion defaults are the motion model
identified from the simulator (``docs/fusion.md``), not tum_ardrone's constants: against
hardware, identify again.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from monoexplore.bus import EncodeOptions, RecorderConfig
from monoexplore.config import from_mapping, to_mapping
from monoexplore.control.config import ControlConfig, TargetConfig
from monoexplore.control.disturbance import DisturbanceConfig
from monoexplore.drone.faults import FaultKind, FaultSpec
from monoexplore.errors import ConfigError
from monoexplore.explore.blank_view import BlankViewConfig
from monoexplore.explore.config import ExploreConfig
from monoexplore.explore.floor_view import FloorViewConfig
from monoexplore.fusion.config import DelayConfig, FusionConfig, MotionModelParams
from monoexplore.mission.consistency import ConsistencyConfig
from monoexplore.mission.scale_recovery import ScaleRecoveryConfig
from monoexplore.slam.config import SlamConfig

#: identified from two 120 s excitation flights of the simulator (navdata + commands only, see
#: ``monoexplore.fusion.identify``); the identified control delay was 0 ms.
SIM_MOTION = MotionModelParams(c1=0.63, c2=15.5, c3=10.0, c4=0.2097, c5=10.5, c6=1.74, c7=2.03,
                               c8=0.694, descent_factor=1.0, tilt_command_limit=1.0)


def simulator_fusion_config() -> FusionConfig:
    """The EKF settings that match the simulated AR.Drone (camera 0.12 m ahead of the body)."""
    return FusionConfig(motion=SIM_MOTION, delay=DelayConfig(control_delay_ms=0.0),
                        t_body_cam_m=(0.12, 0.0, 0.0))


def backend_fusion_config(base: FusionConfig, capabilities: object) -> FusionConfig:
    """(issue 12) The filter for a hardware backend: its declared control delay, and
    tum_ardrone's published motion model instead of the one identified on the simulator
    (identify the real drone with ``monoexplore identify`` and set ``fusion.motion`` with
    ``fusion_from_backend: false`` to fly those instead). (issue 15) On a wall clock the
    SLAM's results come from its own thread, up to ~1 s after their frame when a map is
    being made: the SLAM stream holds the filter back for at least ``WALL_CLOCK_STREAM_MS``
    (through the Tello emulator 140 results arrived after the 400 ms default let the filter
    commit past them, and were rejected)."""
    delay_ms = 1e3 * float(getattr(capabilities, "control_delay_s", 0.0))
    return dataclasses.replace(base, motion=MotionModelParams(), delay=dataclasses.replace(
        base.delay, control_delay_ms=delay_ms,
        stream_timeout_ms=max(base.delay.stream_timeout_ms, WALL_CLOCK_STREAM_MS)))


@dataclass(frozen=True)
class CameraMount:
    """(issue 15) The camera-to-body extrinsics the mission flies: ``source: backend`` takes
    what the backend declares (the simulator: its own mount; a Tello: 12 deg down; an
    AR.Drone: level, 12 cm ahead); ``source: config`` flies ``offset_body_m`` (body frame:
    x forward, y left, z up) and ``pitch_down_rad`` (below level) as given -- a measured
    mount. A run's ``config.yaml`` records the mount it flew as ``source: config``."""

    source: str = "backend"
    offset_body_m: tuple[float, float, float] = (0.12, 0.0, 0.0)
    pitch_down_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.source not in ("backend", "config"):
            raise ConfigError(f"camera_mount.source must be 'backend' or 'config', got "
                              f"{self.source!r}")
        if len(self.offset_body_m) != 3 or not all(
                math.isfinite(v) and abs(v) <= 1.0 for v in self.offset_body_m):
            raise ConfigError("camera_mount.offset_body_m must be three finite numbers within "
                              f"1 m of the body centre, got {self.offset_body_m!r}")
        if not (math.isfinite(self.pitch_down_rad) and abs(self.pitch_down_rad) <= math.pi / 2):
            raise ConfigError("camera_mount.pitch_down_rad must be within +-pi/2, got "
                              f"{self.pitch_down_rad!r}")


def resolve_camera_mount(cfg: MissionConfig, capabilities: object | None) -> MissionConfig:
    """``cfg`` with its camera mount made explicit (``source: config``) and the filter's
    extrinsics (``fusion.t_body_cam_m``, ``fusion.camera_pitch_down_rad``) set from it.
    Without capabilities (a bare drone in a test) and ``source: backend``: ``cfg`` as it is."""
    mount = cfg.camera_mount
    if mount.source == "backend":
        if capabilities is None:
            return cfg
        mount = CameraMount("config", tuple(float(v) for v in getattr(  # type: ignore[arg-type]
            capabilities, "camera_offset_body_m", (0.0, 0.0, 0.0))),
            float(getattr(capabilities, "camera_pitch_down_rad", 0.0)))
    fusion = dataclasses.replace(cfg.fusion, t_body_cam_m=mount.offset_body_m,
                                 camera_pitch_down_rad=mount.pitch_down_rad)
    return dataclasses.replace(cfg, camera_mount=mount, fusion=fusion)


def disturbance_config(cfg: DisturbanceConfig, capabilities: object | None
                       ) -> DisturbanceConfig:
    """(issue 14) The observer's compensation turns the estimated force into tilt commands:
    it needs the backend's tilt per unit command, and is off where the sticks are not tilt
    set-points (a Tello). No capabilities (a bare drone in a test): as configured."""
    if capabilities is None or not cfg.enabled:
        return cfg
    tilt = getattr(capabilities, "tilt_per_command_rad", None)
    if tilt is None:
        return dataclasses.replace(cfg, enabled=False)
    return dataclasses.replace(cfg, max_tilt_rad=float(tilt))


#: (issue 15) a hardware backend's SLAM stream holds the filter back at least this long
WALL_CLOCK_STREAM_MS = 1000.0


def _final_target() -> TargetConfig:
    return TargetConfig(reach_dist_m=0.2, stay_within_m=0.4, stay_time_s=1.0)


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"mission.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class MissionParams:
    """The mission's own parameters (ours unless noted)."""

    control_period_ms: int = 20  # 50 Hz control and state-machine rate
    ekf_pose_period_ms: int = 33  # /ekf/pose at ~30 Hz (tum_ardrone publishes 30 Hz)
    view_period_ms: int = 200  # free-space ray casting from the pose at 5 Hz
    cloud_period_ms: int = 1000  # map points to the planner at most once a second
    # (ours) the threaded mapper may lag the simulated clock by at most this much: a keyframe
    # still waiting after it makes the SLAM node wait for the mapper. In lockstep it stops a
    # loaded machine (or a faster-than-real-time loop) from starving the mapper. On hardware
    # (a wall clock) the node never waits: waiting there stops the control loop itself.
    max_mapping_lag_ms: int = 500
    battery_reserve_pct: float = 20.0  # land at this battery level (outcome "battery")
    max_flight_time_s: float | None = None  # land after this (outcome "time_limit")
    min_range_m: float = 0.45  # altimeter below this in flight: climb (never skim a desk top)
    # (ours, issue 11) a height ceiling on the altimeter's own height (range + the surface
    # below): above it the controller never climbs, it descends. The fresh test grid of
    # 22 Dec (gen-3001) pressed the drone against a 2.9 m ceiling 42 times: the SLAM's
    # height fought the altimeter's, the PID's derivative chattered and its asymmetric
    # limits turned the chatter into a climb. 2.1 m: above the scale recovery's 2.0 m, below
    # every ceiling the generator draws (>= 2.4 m) less the hull.
    max_height_m: float = 2.1
    # (ours, issue 11) the PID's climb derivative on the navdata's measured vertical speed,
    # not the filter's: after a scale recovery on gen-3001 (training since 22 Dec) the
    # filter's vz read -2.9 m/s while the drone climbed at +0.5 m/s, and the derivative
    # commanded a full climb while hovering (the ceiling contacts of that grid)
    vz_from_navdata: bool = True
    # (ours, issue 14) over the ground faster than this (navdata) the drone hovers -- the
    # firmware's hover brakes on its optical flow with the whole tilt -- until below the
    # release speed. Normal flights stay under 0.55 m/s (17 training recordings, 22 Dec); a
    # 1.2 m/s^2 gust pushed airlab to 0.92 m/s and 1.1 m off its path. None: off
    brake_speed_mps: float | None = 0.7
    brake_release_mps: float = 0.25
    # (ours, issue 14) a navdata velocity that jumps by more than this from the last one
    # accepted is a spike (a drone's velocity cannot change by 1 m/s between two packets:
    # 200 m/s2 at 200 Hz): the last accepted velocity stands in for it, and a new level is
    # believed once it has held for navdata_spike_hold packets in a row. 0 = off. Under the
    # catalogue's spikes (5 % of packets, +2 m/s) the speed brake fired 60 times in 10 s and
    # the odometry and the new map's scale took them in: 12 slow wall contacts (gen-1002,
    # fault matrix on 57c1e7e)
    navdata_spike_mps: float = 1.0
    navdata_spike_hold: int = 5
    # (ours, issue 11) tasks fly at this height (None: wherever autoInit ended, 1.1-1.5 m);
    # raycast.clear_max_height_m (0.9 m) proves cells navigable for this height
    cruise_height_m: float | None = 1.1
    step_m: float = 0.5  # a move is flown through intermediate waypoints this far apart
    yaw_step_deg: float = 20.0  # and turns in steps of at most this (keeps PTAM tracking)
    pass_dist_m: float = 0.25  # an intermediate waypoint is passed within this ...
    pass_yaw_deg: float = 8.0  # ... and this yaw error
    task_timeout_s: float = 25.0  # a task not reached by then is dropped (hover, replan)
    lost_frames: int = 5  # consecutive LOST frames (or no image for image_stale_s) = loss
    image_stale_s: float = 0.5  # /drone/image's liveness limit (bus registry)
    regained_frames: int = 10  # consecutive GOOD frames that end a recovery
    recovery_timeout_s: float = 25.0  # recovery not done by then -> land (outcome "lost")
    recovery_hover_s: float = 1.0  # hover at once before flying back (emergency thread)
    recovery_spacing_m: float = 0.3  # good-tracking positions remembered this far apart
    max_blind_travel_m: float = 2.5  # navdata odometry during a recovery beyond this -> land
    recovery_wait_s: float = 3.0  # hover at each recovery point waiting to relocalise
    poor_turn_after_s: float = 4.0  # (ours) hovering with poor tracking this long: turn ...
    poor_turn_deg: float = 45.0  # ... on the spot this much (anticlockwise)
    # (ours, issue 11) a turn on the spot that loses tracking (plain walls) goes on blind on
    # the gyro and optical flow -- no translation -- then holds and excites vertically
    # (SCALE_RECOVERY) so that the SLAM relocalises or starts a map on what it sees now;
    # not tracking a trusted map again blind_wait_s after the turn began: the thesis's
    # recovery. 0 turns this off. 12 s: in the training flights of 2026-12-18 (gen-4, 5, 8)
    # 10 of 14 blind turns tracked again within 2-14 s (median 4.9 s); the other four never
    # did and spent the whole 20 s that was the value before, and the recovery after them
    # regained in ~2 s.
    blind_wait_s: float = 12.0
    nothing_retries: int = 3  # "nothing to explore" answers in a row before landing
    nothing_wait_s: float = 2.0  # hover between such answers (lets the map grow)
    # (ours, issue 11) those answers on a map with less floor proven free than this end the
    # mission as lost (stop_reason nothing_proven_free), not complete: in the fresh test grid
    # of 2026-12-18 three "complete" runs had 0.005-0.09 coverage. 4 m2: a 2 m x 2 m patch,
    # less than the take-off area the autoInit flight looks over in any room.
    min_proven_free_m2: float = 4.0
    navdata_land_after_s: float = 2.0  # navdata stale this long -> land
    landing_timeout_s: float = 15.0  # give up waiting for touchdown after this
    # (ours, issue 11) land on the floor, not on furniture: a landing that starts over a
    # surface the altimeter puts more than land_surface_m above the take-off floor first flies
    # back (on a trusted pose only) to the last place within land_floor_max_m where the
    # altimeter saw the floor, for at most land_move_timeout_s. gen-2001 (18 Dec) came down on
    # a 0.9 m counter, 0.06 m from its edge.
    land_on_floor: bool = True
    land_surface_m: float = 0.2
    land_floor_max_m: float = 2.5
    land_move_timeout_s: float = 8.0
    coverage_sample_s: float = 5.0  # grid snapshots for the coverage curve (<= 10 s)
    init_timeout_s: float = 120.0  # autoInit not done by then -> land (outcome "lost")
    # (ours, issue 11) a failed tracking or scale recovery first starts a new map in the air
    # (SLAM reset, autoInit without take-off, another view per attempt), at most this many
    # times per mission; each is bounded by control.autoinit.max_attempts and init_timeout_s.
    # Not after the blind-travel limit (the pose is no longer known well enough). 0: land.
    max_reinits: int = 2
    # (ours, issue 11) the longest stretch in recovery states (tracking recovery, scale
    # recovery) without a trusted, tracked map before a new map is started (or the drone
    # lands): each state has its own timeout, but they restart each other -- gen-7
    # (training, 22 Dec) cycled recovery -> "regained" on an unscaled map -> scale recovery
    # -> lost for over 100 s. 45 s: one whole scale recovery (40 s) still fits.
    untrusted_limit_s: float = 45.0

    def __post_init__(self) -> None:
        for name in ("min_range_m", "max_height_m", "control_period_ms", "ekf_pose_period_ms",
                     "view_period_ms",
                     "cloud_period_ms", "max_mapping_lag_ms", "step_m", "yaw_step_deg",
                     "pass_dist_m", "pass_yaw_deg", "task_timeout_s", "image_stale_s",
                     "recovery_timeout_s", "recovery_spacing_m", "max_blind_travel_m",
                     "recovery_wait_s", "nothing_wait_s", "poor_turn_after_s", "poor_turn_deg",
                     "navdata_land_after_s", "landing_timeout_s", "init_timeout_s",
                     "land_surface_m", "land_floor_max_m", "land_move_timeout_s",
                     "untrusted_limit_s"):
            _check_positive(name, getattr(self, name))
        _check_positive("brake_release_mps", self.brake_release_mps)
        if self.brake_speed_mps is not None:
            _check_positive("brake_speed_mps", self.brake_speed_mps)
            if self.brake_release_mps >= self.brake_speed_mps:
                raise ConfigError("mission.brake_release_mps must be below brake_speed_mps")
        if not 0.0 <= self.battery_reserve_pct < 100.0:
            raise ConfigError("mission.battery_reserve_pct must be in [0, 100)")
        if self.max_flight_time_s is not None:
            _check_positive("max_flight_time_s", self.max_flight_time_s)
        if not (math.isfinite(self.min_proven_free_m2) and self.min_proven_free_m2 >= 0):
            raise ConfigError("mission.min_proven_free_m2 must be >= 0, got "
                              f"{self.min_proven_free_m2}")
        if not (math.isfinite(self.blind_wait_s) and self.blind_wait_s >= 0):
            raise ConfigError(f"mission.blind_wait_s must be >= 0, got {self.blind_wait_s}")
        if self.cruise_height_m is not None:
            _check_positive("cruise_height_m", self.cruise_height_m)
        if not 0 < self.coverage_sample_s <= 10.0:
            raise ConfigError("mission.coverage_sample_s must be in (0, 10] (DESIGN §4)")
        if not (math.isfinite(self.navdata_spike_mps) and self.navdata_spike_mps >= 0):
            raise ConfigError("mission.navdata_spike_mps must be >= 0 (0 = off), got "
                              f"{self.navdata_spike_mps}")
        for name in ("lost_frames", "regained_frames", "nothing_retries", "navdata_spike_hold"):
            if getattr(self, name) < 1:
                raise ConfigError(f"mission.{name} must be >= 1")
        if self.max_reinits < 0:
            raise ConfigError(f"mission.max_reinits must be >= 0, got {self.max_reinits}")


@dataclass(frozen=True)
class FaultConfig:
    """Fault injection in the drone node (tests and kill tests; None = off)."""

    blackout_start_s: float | None = None  # camera frames black from this flight time ...
    blackout_duration_s: float = 2.0  # ... for this long
    slam_reset_s: float | None = None  # drop the SLAM map at this flight time (a map reset)
    # (issue 14) faults on the drone's messages and commands (drone/faults.py), scheduled by
    # flight time, e.g. {kind: frame_drop, at_s: 30, duration_s: 20, strength: 0.3}
    inject: tuple[FaultSpec, ...] = ()
    seed: int = 0  # of the random faults (drops, NaNs, spikes, jitter)

    def __post_init__(self) -> None:
        _check_positive("faults.blackout_duration_s", self.blackout_duration_s)
        self.scheduled()  # the blackout as a FaultSpec: its checks apply here

    def scheduled(self) -> tuple[FaultSpec, ...]:
        """Every fault on the drone's messages: ``inject`` plus the blackout fields (the
        ``--blackout-at`` flag) as a ``camera_blackout`` -- one mechanism for both."""
        if self.blackout_start_s is None:
            return self.inject
        return (*self.inject, FaultSpec(FaultKind.CAMERA_BLACKOUT, self.blackout_start_s,
                                        self.blackout_duration_s))


@dataclass(frozen=True)
class MissionConfig:
    """Everything a mission needs, one tree."""

    mission: MissionParams = field(default_factory=MissionParams)
    slam: SlamConfig = field(default_factory=SlamConfig)
    inline_mapper: bool = False  # True: deterministic (tests, replay fixtures), slower
    fusion: FusionConfig = field(default_factory=simulator_fusion_config)
    # (issue 12) on a hardware backend, the filter's control delay and motion model come
    # from the backend (backend_fusion_config); False: fly ``fusion`` as given
    fusion_from_backend: bool = True
    # (issue 15) the camera-to-body extrinsics (sets fusion.t_body_cam_m and
    # fusion.camera_pitch_down_rad; resolve_camera_mount)
    camera_mount: CameraMount = field(default_factory=CameraMount)
    control: ControlConfig = field(default_factory=lambda: ControlConfig(target=_final_target()))
    explore: ExploreConfig = field(default_factory=ExploreConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    scale_recovery: ScaleRecoveryConfig = field(default_factory=ScaleRecoveryConfig)
    consistency: ConsistencyConfig = field(default_factory=ConsistencyConfig)
    blank_view: BlankViewConfig = field(default_factory=BlankViewConfig)
    floor_view: FloorViewConfig = field(default_factory=FloorViewConfig)
    recorder: RecorderConfig = field(default_factory=lambda: RecorderConfig(
        encode=EncodeOptions(jpeg_quality=75)))  # (ours) 75: a third of q90's bytes


# --- configuration at the edge (issue 12) ------------------------------------------------------
def _merge(base: dict, over: Mapping, path: str = "") -> dict:
    """``over`` laid onto ``base`` key by key (nested mappings merge; anything else replaces);
    keys ``base`` lacks are kept so that the strict loader names them."""
    out = dict(base)
    for k, v in over.items():
        if not isinstance(k, str):
            raise ConfigError(f"{path or 'config'}: keys must be strings, got {k!r}")
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v, f"{path}.{k}" if path else k)
        else:
            out[k] = v
    return out


def mission_config_from(data: Mapping | None, base: MissionConfig | None = None
                        ) -> MissionConfig:
    """``data`` (any part of the tree, e.g. ``{"explore": {"raycast": {...}}}``) over ``base``
    (default: the mission defaults, which differ from the components' class defaults, e.g.
    the simulator's fusion extrinsics). Unknown keys and bad values raise ConfigError with
    the dotted path."""
    base = base or MissionConfig()
    if data is None:
        return base
    if not isinstance(data, Mapping):
        raise ConfigError(f"config: expected a mapping at the top, got {type(data).__name__}")
    return from_mapping(MissionConfig, _merge(to_mapping(base), data))


def load_mission_config(path: str | Path | None) -> MissionConfig:
    """``--config FILE``: a YAML file with any part of the tree (None: the defaults)."""
    if path is None:
        return MissionConfig()
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = getattr(exc, "problem", None) or type(exc).__name__
        raise ConfigError(f"config file {p} is not valid YAML: {what}{where}") from None
    try:
        return mission_config_from(data)
    except ConfigError as exc:
        raise ConfigError(f"config file {p}: {exc}") from None


def mission_config_yaml(cfg: MissionConfig) -> str:
    """The whole effective tree as YAML (``config show``, a run's ``config.yaml``)."""
    return yaml.safe_dump(to_mapping(cfg), sort_keys=False)
