"""Parameters of the exploration manager (thesis §3.3, §5.2-5.3), one frozen tree.

Defaults are the thesis's where it states them; where it does not, the choice is marked
"(ours)" and explained in ``docs/explore.md``. Load from a mapping with
``monoexplore.config.from_mapping(ExploreConfig, data)``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from monoexplore.errors import ConfigError


class StrategyKind(enum.StrEnum):
    """Which exploration strategy the :class:`~monoexplore.explore.planner.Planner` runs."""

    DYNAMIC = "dynamic"  # thesis §5.3.1 (the chosen strategy)
    CIRCLE = "circle"  # thesis §5.3, Fig. 5.7 (a)
    STAR = "star"  # Fig. 5.7 (b)
    DOUBLE_HALF_STAR = "double_half_star"  # Fig. 5.7 (c)
    NEAREST_FRONTIER = "nearest_frontier"  # Yamauchi 1997 baseline
    # (issue 12) tum_ardrone's 1 m x 1 m square from the start, in the map's axes, heading
    # kept: not an exploration strategy but the scripted path ``bench control`` flies on the
    # mission's own loop
    SQUARE = "square"


class FreeSpaceMode(enum.StrEnum):
    """How rays mark free space (``raycast.mode``; see ``docs/explore.md``)."""

    POINT_RAYS = "point_rays"  # (ours, default) 3-D rays camera -> map points, low part only
    FOV_RAYS = "fov_rays"  # thesis §5.2.2 as printed: 2-D rays to the first obstacle cell


class RayEnds(enum.StrEnum):
    """Where point rays end (``raycast.rays_to``; see ``docs/explore.md``)."""

    SEEN = "seen"  # (ours, default, issue 11) the points the camera measured in that frame
    MAP = "map"  # every map point in the view wedge, seen from this pose or not


class DistanceMethod(enum.StrEnum):
    """Distance transform used by the planner (both are kept; see ``distance.py``)."""

    EDT = "edt"  # exact Euclidean (SciPy), fast: the default
    DRA = "dra"  # dead-reckoning, thesis Algorithm 4 (readable, slow pure Python)


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a positive number, got {value!r}")


@dataclass(frozen=True, slots=True)
class CloudFilterConfig:
    """§5.2.2: radius outlier removal then a pass-through on z (map frame)."""

    radius_m: float = 0.2  # (ours) PCL RadiusOutlierRemoval search radius
    min_neighbours: int = 2  # (ours) other points needed within radius_m to keep a point
    z_min_m: float = 0.2  # thesis: drop points under 0.2 m
    z_max_m: float = 3.0  # thesis: drop points over 3 m

    def __post_init__(self) -> None:
        _positive("cloud_filter.radius_m", self.radius_m)
        if self.min_neighbours < 0:
            raise ConfigError(
                f"cloud_filter.min_neighbours must be >= 0, got {self.min_neighbours}"
            )
        if not self.z_min_m < self.z_max_m:
            raise ConfigError("cloud_filter.z_min_m must be below cloud_filter.z_max_m")


@dataclass(frozen=True, slots=True)
class GridConfig:
    """The occupancy grid (``nav_msgs/OccupancyGrid`` semantics, rows = y, cols = x).

    The default (ours) covers 34 m x 34 m centred on the take-off point, so any room up to
    16 m across (the largest the room generator draws: no two points of the floor further
    apart) fits whatever the take-off position inside it, with 1 m to spare.
    """

    resolution_m: float = 0.1  # (ours) the thesis does not state its cell size
    width_cells: int = 340
    height_cells: int = 340
    origin_xy_m: tuple[float, float] = (-17.0, -17.0)  # map-frame corner of cell (0, 0)
    density_probabilities: tuple[float, ...] = (0.1, 0.4, 0.7, 1.0)  # eq. 5.3: 1, 2, 3, >3 pts
    occupied_threshold: float = 1.0 / 3.0  # thesis: obstacle if probability > 1/3

    def __post_init__(self) -> None:
        _positive("grid.resolution_m", self.resolution_m)
        if self.width_cells < 3 or self.height_cells < 3:
            raise ConfigError("grid.width_cells and grid.height_cells must be >= 3")
        probs = self.density_probabilities
        if not probs or any(not 0.0 <= p <= 1.0 for p in probs):
            raise ConfigError("grid.density_probabilities must be probabilities in [0, 1]")
        if list(probs) != sorted(probs):
            raise ConfigError("grid.density_probabilities must not decrease with the count")
        if not 0.0 <= self.occupied_threshold < 1.0:
            raise ConfigError("grid.occupied_threshold must be in [0, 1)")


@dataclass(frozen=True, slots=True)
class RaycastConfig:
    """§5.2.2 / Algorithm 2: free space from Bresenham rays over the camera's field of view.

    ``point_rays`` (the default, ours) casts a ray from the camera to every map point in the
    field of view and clears only the cells it crosses at most ``clear_max_height_m`` above the
    floor, stopping where it passes below the points standing in a cell; ``fov_rays`` is the
    thesis's 2-D version (81 rays, free up to the first obstacle cell).
    """

    mode: FreeSpaceMode = FreeSpaceMode.POINT_RAYS
    rays_to: RayEnds = RayEnds.SEEN
    fov_deg: float = 80.0  # thesis: 40 deg left to 40 deg right
    ray_step_deg: float = 1.0  # thesis: one ray per degree (fov_rays)
    max_range_m: float | None = None  # thesis: rays run to the end of the grid
    # (ours) a ray this low proves a cell navigable at the 1.1 m cruise height: nothing there
    # reaches within 0.10 m of the hull's bottom (1.04 m). With the camera's lowest ray at
    # 25.7 deg, cruise - 0.16 m is the largest margin that still proves the cells just ahead
    # of the visited square (a taller margin leaves an unproven gap there after every turn)
    clear_max_height_m: float = 0.94
    # (ours, issue 11) a ray this low proves a cell empty down to the floor: only such cells
    # are published free (low plain furniture, 0.3 m and up, is never reported free)
    report_max_height_m: float = 0.25
    vertical_half_fov_deg: float = 30.0  # (ours) camera 25.7 deg + pitch; points outside unseen
    floor_min_m: float = -0.3  # (ours) lowest map point used as a ray end (floor noise)
    block_margin_m: float = 0.1  # (ours) a ray stops below a cell's point height + this
    block_dilation_cells: int = 1  # (ours) point heights spread to 8-neighbours (gaps in faces)
    end_margin_cells: int = 2  # (ours) the last cells before a ray's map point stay unknown
    # (ours) thesis 2-D rays, stopped by any point, this far; 0 (issue 11): they assumed free
    # space a plain counter stood in, and the drone flew into it
    near_range_m: float = 0.0

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "mode", FreeSpaceMode(self.mode))
        except ValueError:
            modes = ", ".join(m.value for m in FreeSpaceMode)
            raise ConfigError(f"raycast.mode must be one of {modes}, got {self.mode!r}") from None
        try:
            object.__setattr__(self, "rays_to", RayEnds(self.rays_to))
        except ValueError:
            ends = ", ".join(m.value for m in RayEnds)
            raise ConfigError(f"raycast.rays_to must be one of {ends}, got {self.rays_to!r}"
                              ) from None
        _positive("raycast.fov_deg", self.fov_deg)
        _positive("raycast.ray_step_deg", self.ray_step_deg)
        _positive("raycast.clear_max_height_m", self.clear_max_height_m)
        _positive("raycast.report_max_height_m", self.report_max_height_m)
        if self.report_max_height_m > self.clear_max_height_m:
            raise ConfigError("raycast.report_max_height_m must not exceed clear_max_height_m")
        _positive("raycast.vertical_half_fov_deg", self.vertical_half_fov_deg)
        if not (math.isfinite(self.near_range_m) and self.near_range_m >= 0):
            raise ConfigError(f"raycast.near_range_m must be >= 0, got {self.near_range_m}")
        if self.max_range_m is not None:
            _positive("raycast.max_range_m", self.max_range_m)
        if not (math.isfinite(self.floor_min_m) and self.floor_min_m < self.clear_max_height_m):
            raise ConfigError("raycast.floor_min_m must be finite and below clear_max_height_m")
        if not (math.isfinite(self.block_margin_m) and self.block_margin_m >= 0):
            raise ConfigError(f"raycast.block_margin_m must be >= 0, got {self.block_margin_m}")
        for name in ("block_dilation_cells", "end_margin_cells"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f"raycast.{name} must be an integer >= 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class VisitedConfig:
    """§5.2.3: a square of the drone's size centred on each pose is visited."""

    side_m: float = 0.7

    def __post_init__(self) -> None:
        _positive("visited.side_m", self.side_m)


@dataclass(frozen=True, slots=True)
class TargetConfig:
    """§5.3.1: First-Fitting-Cell candidates and the utility functions (eqs. 5.5-5.8)."""

    safety_distance_m: float = 1.2  # thesis: never target a cell closer than 1.2 m to an object
    theta_obj_m: float = 1.2  # (ours) eq. 5.5 preferred distance from objects
    theta_unk_m: float = 0.5  # (ours) eq. 5.5 preferred distance from unknown space
    fov_sector_deg: float = 80.0  # light-grey sector of Fig. 5.8 (the camera's field of view)
    forward_sector_deg: float = 180.0  # grey sector: the whole half-plane in front
    path_clearance_m: float = 0.6  # (ours) an FFC ray stops where it passes closer than this
    require_known_free: bool = True  # (ours) an FFC ray stops at the first unknown cell
    no_explore_radius_m: float = 0.5  # (ours) exclusion disc around tracking-loss positions
    fallback_radius_m: float = 0.5  # thesis: fixed circle (the first dynamic strategy's 50 cm)
    fallback_yaw_offset_deg: float = 45.0  # thesis: current orientation +- pi/4
    utility_epsilon_m3: float = 1.25e-4  # (ours) floor of |d_obj * d_unk^2| in eq. 5.6
    forward_half_angle_deg: float = 45.0  # (ours) FORWARD if the move is within this of yaw
    # (ours, issue 11) unknown space may hide a featureless wall or plain furniture: a target
    # keeps this far from it, and a path this far (or as far as the drone already is)
    unknown_clearance_m: float = 0.5
    path_unknown_clearance_m: float = 0.45  # hull 0.26 m + control and estimate error
    # (ours, issue 11) unknown seams at most this many cells wide between proven cells (not
    # touching an obstacle) do not count as unknown for planning: 1 cell = 0.1 m, narrower
    # than any obstacle of the room distribution (pillars and stools are >= 0.3 m across);
    # 0 = every unknown cell counts (the grid published is unchanged either way)
    unknown_gap_cells: int = 1
    frontier_fallback: bool = True  # (ours) no FFC target: fly to the nearest frontier,
    look_after_nones: int = 2  # then, after this many "nothing" answers, look around

    def __post_init__(self) -> None:
        for name in ("safety_distance_m", "fov_sector_deg", "forward_sector_deg",
                     "fallback_radius_m", "utility_epsilon_m3", "no_explore_radius_m"):
            _positive(f"targets.{name}", getattr(self, name))
        if not self.fov_sector_deg <= self.forward_sector_deg <= 360.0:
            raise ConfigError("targets: need fov_sector_deg <= forward_sector_deg <= 360")
        if self.path_clearance_m > self.safety_distance_m:
            raise ConfigError("targets.path_clearance_m must not exceed safety_distance_m")
        if not isinstance(self.unknown_gap_cells, int) or self.unknown_gap_cells < 0:
            raise ConfigError("targets.unknown_gap_cells must be an integer >= 0, got "
                              f"{self.unknown_gap_cells!r}")
        for name in ("unknown_clearance_m", "path_unknown_clearance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"targets.{name} must be a number >= 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class OrientationConfig:
    """§5.3.1 'next target orientation': Algorithm 5, eq. 5.9 and Algorithm 6."""

    half_window_deg: int = 30  # Algorithm 5: gamma in [-pi/6, pi/6]
    occlusion_ratio: float = 5.0  # one half at least five times more occluded than the other
    view_range_m: float | None = None  # (ours) None: a line of sight runs to the grid's edge

    def __post_init__(self) -> None:
        if not 1 <= self.half_window_deg <= 179:
            raise ConfigError("orientation.half_window_deg must be in 1..179")
        if self.occlusion_ratio < 1.0:
            raise ConfigError("orientation.occlusion_ratio must be >= 1")
        if self.view_range_m is not None:
            _positive("orientation.view_range_m", self.view_range_m)


@dataclass(frozen=True, slots=True)
class StaticConfig:
    """§5.3 static paths (Fig. 5.7): 45 deg turns and a configurable step."""

    step_m: float = 0.5  # thesis: "a given step, configurable before launch" (value ours)
    turn_deg: float = 45.0
    square_m: float = 1.0  # ``square``: tum_ardrone's 1 m x 1 m square ...
    square_laps: int = 2  # ... flown this many times

    def __post_init__(self) -> None:
        _positive("static.step_m", self.step_m)
        _positive("static.turn_deg", self.turn_deg)
        _positive("static.square_m", self.square_m)
        if not (isinstance(self.square_laps, int) and self.square_laps >= 1):
            raise ConfigError(f"static.square_laps must be an integer >= 1, got "
                              f"{self.square_laps!r}")


@dataclass(frozen=True, slots=True)
class FrontierConfig:
    """Nearest-frontier baseline (Yamauchi 1997; thesis §3.3.2 'frontier based')."""

    min_frontier_size_m: float = 0.65  # thesis: about the drone width (0.52 m) + 10-15 cm
    clearance_m: float = 1.2  # path and target clearance; the planner's safety distance
    # (ours, issue 11) an unknown cell looked at from within look_range_m this many times
    # without turning free or occupied shows nothing to map (a plain wall): no frontier
    look_range_m: float = 2.5
    retire_looks: int = 15
    # (ours, issue 11) the dynamic strategy's frontier fallback may also look at a frontier
    # from this far, across proven cells: a level camera at the 1.1 m cruise height sees the
    # floor only from ~2.3 m out, so the floor along a wall is proven from the far side of
    # the room, not next to it (gen-5, training: `complete` with the strip along two walls
    # unknown). A frontier cell is looked at from afar at most max_far_looks times, each look
    # counting its whole camera cone (planner.far_look_cover); () = off.
    far_view_m: tuple[float, ...] = (2.4, 3.4)
    max_far_looks: int = 2
    # ... each followed by a sideways step this long at the look's heading: the floor view
    # needs a baseline between two frames of the same floor (0 = no step)
    parallax_step_m: float = 0.4
    # ... and its goals keep this far from obstacles (its paths: targets.path_clearance_m):
    # below half the narrowest arm of the room distribution (1.6 m), or no arm is ever a
    # goal; 1.2 m left no goal at all in a 3 m wide room with a few stray points (gen-8)
    fallback_goal_clearance_m: float = 0.75

    def __post_init__(self) -> None:
        if self.far_view_m and not (len(self.far_view_m) == 2
                                    and 0 < self.far_view_m[0] < self.far_view_m[1]):
            raise ConfigError("frontier.far_view_m must be () or (near, far) with "
                              f"0 < near < far, got {self.far_view_m!r}")
        if not (math.isfinite(self.parallax_step_m) and 0 <= self.parallax_step_m <= 1.0):
            raise ConfigError("frontier.parallax_step_m must be in [0, 1] m, got "
                              f"{self.parallax_step_m!r}")
        if not isinstance(self.max_far_looks, int) or self.max_far_looks < 0:
            raise ConfigError("frontier.max_far_looks must be an integer >= 0, got "
                              f"{self.max_far_looks!r}")
        _positive("frontier.fallback_goal_clearance_m", self.fallback_goal_clearance_m)
        _positive("frontier.min_frontier_size_m", self.min_frontier_size_m)
        _positive("frontier.clearance_m", self.clearance_m)
        _positive("frontier.look_range_m", self.look_range_m)
        if not isinstance(self.retire_looks, int) or self.retire_looks < 1:
            raise ConfigError(f"frontier.retire_looks must be an integer >= 1, "
                              f"got {self.retire_looks!r}")


@dataclass(frozen=True, slots=True)
class ExploreConfig:
    """Everything the exploration manager needs; thesis defaults."""

    strategy: StrategyKind = StrategyKind.DYNAMIC
    distance_method: DistanceMethod = DistanceMethod.EDT
    cloud_filter: CloudFilterConfig = field(default_factory=CloudFilterConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    raycast: RaycastConfig = field(default_factory=RaycastConfig)
    visited: VisitedConfig = field(default_factory=VisitedConfig)
    targets: TargetConfig = field(default_factory=TargetConfig)
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    static: StaticConfig = field(default_factory=StaticConfig)
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
