"""The exploration manager's facade: ``update(cloud, pose)`` then ``decide(pose) -> Strategy``.

A plain object (no bus, no thread): a node wraps it. Every public method takes the one lock,
so a rescale (§5.2.4) never interleaves with a map update or a decision.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np

from monoexplore.errors import SensorError
from monoexplore.explore.cloud_filter import filter_cloud_layers
from monoexplore.explore.config import ExploreConfig, RayEnds, StrategyKind
from monoexplore.explore.decision import (
    Decision,
    DecisionKind,
    decide_dynamic,
    decide_frontier,
    decide_look,
    decide_parallax,
    hover,
    signed_deg,
)
from monoexplore.explore.distance import DistanceMaps
from monoexplore.explore.frontier import FrontierPlan, view_cone
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.occupancy import OccupancyMap, unknown_gaps
from monoexplore.explore.raycast import table_for
from monoexplore.explore.rescale import check_rescale
from monoexplore.explore.static_strategies import StaticPlan
from monoexplore.explore.targets import PlanningMaps, grid_diagonal_m
from monoexplore.explore.visited import VisitedMap, disc_mask
from monoexplore.messages import GridCells, Header, OccupancyGrid, PointCloud, PoseStamped, Strategy

PoseLike = DronePose | PoseStamped
CloudLike = np.ndarray | PointCloud


def as_pose(pose: PoseLike) -> DronePose:
    return pose if isinstance(pose, DronePose) else DronePose.from_pose_stamped(pose)


def far_look_cover(geo: GridGeometry, plan: FrontierPlan, cfg: ExploreConfig) -> np.ndarray:
    """What a far look covers, to be counted once: the camera's ``raycast.fov_deg`` cone
    from the goal cell out to the far view's range + 0.5 m, and the cells within 0.5 m of
    the frontier cell looked at. After ``frontier.max_far_looks`` counts a frontier cell is
    not looked at from afar again. Counting the cone, not only the looked-at place, bounds
    the looks from one spot (a long strip along a wall was otherwise looked at place by
    place from the same cell: the airlab main job's regression of 2026-12-18)."""
    reach = (max(cfg.frontier.far_view_m) + 0.5) / geo.resolution_m
    cone = view_cone(geo.shape, plan.row, plan.col, plan.look_deg,
                     cfg.raycast.fov_deg / 2.0, reach)
    return cone | disc_mask(geo, np.array([geo.centre_of(*plan.front_cell)]), 0.5)


class Planner:
    """Occupancy + visited grids, distance maps, and the configured strategy."""

    def __init__(self, config: ExploreConfig | None = None, frame_id: str = "map") -> None:
        self.config = config or ExploreConfig()
        self.frame_id = frame_id
        self.occupancy = OccupancyMap(self.config.grid, self.config.raycast)
        geo = self.occupancy.geometry
        t = self.config.targets
        self.visited = VisitedMap(geo, self.config.visited.side_m, t.no_explore_radius_m)
        self.distances = DistanceMaps(self.config.distance_method, geo.resolution_m)
        self._table = table_for(geo)
        self._static: StaticPlan | None = None
        self._last_cloud = np.zeros((0, 0))  # unchanged SLAM maps are not filtered again
        self._lock = threading.RLock()
        self._seq = 0
        self.last_decision: Decision | None = None
        self.decision_ms: list[float] = []
        # x, y, yaw of the camera views integrated, 0.1 m / 10 deg apart (the look-around)
        self._views: deque[tuple[float, float, float]] = deque(maxlen=20000)
        self._none_streak = 0  # "nothing" decisions in a row (look-around after a few)
        self._far_looks = np.zeros(geo.shape, dtype=np.int16)  # far looks at each cell
        self._parallax_due = False  # a far look was decided: a sideways step comes next
        # unknown seams the planner crosses, and the unknown space left, per map version
        self._gaps_version: tuple[int, int] | None = None
        self._gaps = self._hidden = np.zeros(geo.shape, dtype=bool)

    # --- inputs -------------------------------------------------------------------------------
    def update(self, cloud: CloudLike | None = None, pose: PoseLike | None = None,
               seen: CloudLike | None = None, looks: bool = True) -> bool:
        """New map points (the whole current SLAM map, map frame) and/or a new pose.

        The cloud is filtered (§5.2.2) and replaces the obstacle layer. A pose with ``seen``
        is a camera pose and the points that frame measured: rays to them add free cells (and
        close looks). A pose alone is the drone's fused pose: its visited square -- and, with
        ``raycast.rays_to: map``, rays to every map point in view. True if the occupancy grid
        changed.
        """
        with self._lock:
            changed = False
            if cloud is not None:
                changed |= self._set_cloud(cloud)
            if pose is not None:
                p = as_pose(pose)
                if seen is not None:
                    pts = np.asarray(seen.points if isinstance(seen, PointCloud) else seen)
                    changed |= self._view(p, pts, looks)
                else:
                    self.visited.mark(p)
                    if self.config.raycast.rays_to is RayEnds.MAP:
                        changed |= self._view(p, None)
            return changed

    def _view(self, p: DronePose, seen: np.ndarray | None, looks: bool = True) -> bool:
        last = self._views[-1] if self._views else None
        if last is None or math.hypot(p.x - last[0], p.y - last[1]) > 0.1 or abs(
                math.remainder(p.yaw - last[2], math.tau)) > math.radians(10):
            self._views.append((p.x, p.y, p.yaw))
        changed = self.occupancy.integrate_view(p, seen)
        if looks:
            self.occupancy.count_looks(p, self.config.frontier.look_range_m)
        return changed

    def _set_cloud(self, cloud: CloudLike) -> bool:
        """Filter and grid a new SLAM map; an unchanged map is not filtered again."""
        pts = np.asarray(cloud.points if isinstance(cloud, PointCloud) else cloud)
        if pts.shape == self._last_cloud.shape and np.array_equal(pts, self._last_cloud):
            return False
        obstacles, ray_ends = filter_cloud_layers(  # raises before any change
            pts, self.config.cloud_filter, self.config.raycast.floor_min_m)
        self._last_cloud = pts.copy()
        return self.occupancy.set_points(obstacles, ray_ends)

    def rescale(self, fixed_point: tuple[float, ...], factor: float) -> None:
        """§5.2.4: the SLAM scale changed by ``factor`` about ``fixed_point`` (map frame)."""
        fixed = check_rescale(fixed_point, factor)
        with self._lock:
            self.occupancy.rescale(fixed, factor)
            self._last_cloud = np.zeros((0, 0))
            self.visited.rescale(fixed, factor)
            if self._static is not None:
                self._static.rescale(fixed, factor)

    def mark_looked(self, x: float, y: float, yaw: float) -> None:
        """(ours, issue 11) A heading turned to from (x, y) that showed nothing trackable
        counts as looked along: the look-around does not turn there again."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise SensorError(f"looked-at pose must be finite, got ({x}, {y}, {yaw})")
        with self._lock:
            self._views.append((x, y, yaw))

    def tracking_lost(self, x: float, y: float) -> None:
        """§5.3.2: save a tracking-loss position as not explorable."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise SensorError(f"tracking-loss position must be finite, got ({x}, {y})")
        with self._lock:
            self.visited.add_no_explore(x, y)

    # --- decision -----------------------------------------------------------------------------
    def maps(self) -> PlanningMaps:
        """Snapshot of the layers a decision reads (distance maps refreshed if stale)."""
        with self._lock:
            occ, visited = self.occupancy, self.visited.visited
            # the drone's own trail is not unknown space: it flew there (issue 11: a start cell
            # counted as unknown let any path hug unknown space, a proven one blocked it)
            version = (occ.version, int(visited.sum()))
            if self._gaps_version != version:  # the seams change only with the map
                hidden = occ.unknown & ~visited
                self._gaps = unknown_gaps(hidden, occ.obstacle,
                                          self.config.targets.unknown_gap_cells)
                self._hidden = hidden & ~self._gaps
                self._gaps_version = version
            gaps = self._gaps
            self.distances.update(occ.obstacle, self._hidden, version)
            cap = grid_diagonal_m(occ.geometry)
            return PlanningMaps(
                occ.geometry, self._table, occ.obstacle.copy(), occ.known_free | gaps,
                self.visited.visited.copy(), self.visited.no_explore.copy(),
                np.minimum(self.distances.obstacle_m, cap),
                np.minimum(self.distances.unknown_m, cap),
            )

    def proven_free_m2(self) -> float:
        """Floor area the map has proven free (m^2): the views' free cells and the
        altimeter's floor readings, not the seams crossed by the planner nor the trail."""
        with self._lock:
            occ = self.occupancy
            n = int((occ.known_free & ~occ.obstacle).sum())
            return n * occ.geometry.resolution_m ** 2

    def plan(self, pose: PoseLike) -> Decision:
        """The next action for the configured strategy (a :class:`Decision`)."""
        p = as_pose(pose)
        with self._lock:
            t0 = time.perf_counter()
            decision = self._plan(p)
            self.decision_ms.append((time.perf_counter() - t0) * 1e3)
            self.last_decision = decision
            return decision

    def prove_floor(self, x: float, y: float, radius_m: float) -> None:
        """An altimeter reading of the floor below (x, y): the cells within radius_m are free
        to the floor (and navigable)."""
        with self._lock:
            self.occupancy.prove_floor(x, y, radius_m)

    def free_run_m(self, pose: PoseLike, max_m: float) -> float:
        """How far the map is navigable straight along the pose's heading (up to max_m)."""
        with self._lock:
            return self.occupancy.free_run_m(as_pose(pose), max_m)

    def withdraw_ahead(self, pose: PoseLike, from_m: float, to_m: float, half_deg: float
                       ) -> None:
        """The map was wrong ahead (a blank view): those cells are unknown again."""
        with self._lock:
            self.occupancy.withdraw_wedge(as_pose(pose), from_m, to_m, half_deg)

    def _look_around(self, p: DronePose) -> Decision:
        """Nothing to fly to: first hover and let the map grow (a pure rotation can lose a
        monocular tracker); after ``look_after_nones`` such answers from here, turn on the
        spot to a heading not yet looked along from here (each at most once)."""
        self._none_streak += 1
        if self._none_streak <= self.config.targets.look_after_nones:
            return hover(p)
        d = decide_look(np.array(self._views).reshape(-1, 3), p)
        if d.kind is DecisionKind.LOOK:  # asked once: never again from here
            self._views.append((p.x, p.y, math.radians(d.yaw_deg)))
            self._none_streak = 0
        return d

    def _looked_from_afar(self, plan: FrontierPlan) -> None:
        """A far look: the cells it covers are counted once (:func:`far_look_cover`)."""
        self._far_looks += far_look_cover(self.occupancy.geometry, plan, self.config)
        self._parallax_due = True

    def worth_looking_at(self) -> np.ndarray:
        """Unknown cells not yet looked at closely ``frontier.retire_looks`` times: frontiers
        border these; a plain wall, looked at and still unknown, stops being one."""
        occ = self.occupancy
        return occ.unknown & ~self.visited.visited & (
            occ.looks < self.config.frontier.retire_looks)

    def _plan(self, p: DronePose) -> Decision:
        kind = self.config.strategy
        if kind is StrategyKind.DYNAMIC:
            maps = self.maps()
            if self._parallax_due:  # the step after a far look (then plan as usual)
                self._parallax_due = False
                d = decide_parallax(maps, p, self.config)
                if d.is_action:
                    return d
            d = decide_dynamic(maps, p, self.config)
            if d.kind is DecisionKind.NONE and self.config.targets.frontier_fallback:
                d = decide_frontier(maps, self.worth_looking_at(), p, self.config,
                                    self._far_looks >= self.config.frontier.max_far_looks,
                                    self._looked_from_afar)
            if d.kind is DecisionKind.NONE and self.config.targets.frontier_fallback:
                d = self._look_around(p)
            else:
                self._none_streak = 0
            return d
        if kind is StrategyKind.NEAREST_FRONTIER:
            return decide_frontier(self.maps(), self.worth_looking_at(), p, self.config)
        if self._static is None:
            self._static = StaticPlan(kind, p, self.config.static)
        wp = self._static.next()
        if wp is None:
            return hover(p)
        return Decision(DecisionKind.STATIC, wp.x, wp.y, p.z, signed_deg(math.degrees(wp.yaw)),
                        wp.direction, wp.rot)

    def decide(self, pose: PoseLike, altitude_m: float | None = None) -> Strategy:
        """The thesis's ``Strategy`` message for :meth:`plan` (SENDING_ACTION, or
        DRONE_HOVERING at the current pose when there is nothing safe to do)."""
        p = as_pose(pose)
        decision = self.plan(p)
        with self._lock:
            self._seq += 1
            header = Header(self._seq, p.stamp_ns, self.frame_id)
        return decision.to_strategy(header, p.z if altitude_m is None else altitude_m)

    # --- outputs ------------------------------------------------------------------------------
    def occupancy_msg(self, header: Header) -> OccupancyGrid:
        with self._lock:
            return self.occupancy.to_msg(header)

    def visited_msg(self, header: Header) -> GridCells:
        with self._lock:
            return self.visited.to_msg(header)
