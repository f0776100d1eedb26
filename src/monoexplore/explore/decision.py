"""One planning decision: target position, orientation, translation and rotation direction.

The dynamic strategy of thesis §5.3.1 assembled from its parts, and the ``Strategy`` message
(§5.3.2, DESIGN §3) that carries a decision to the drone side.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from monoexplore.explore.config import ExploreConfig
from monoexplore.explore.frontier import FrontierPlan, nearest_frontier
from monoexplore.explore.grid import DronePose
from monoexplore.explore.orientation import (
    OrientationKind,
    choose_orientation,
    fallback_orientation,
    good_orientations,
    rotation_direction,
    translation_direction,
)
from monoexplore.explore.raycast import lines_of_sight_hit
from monoexplore.explore.targets import PlanningMaps, TargetKind, choose_target
from monoexplore.messages import Direction, DroneState, Header, Rotation, Strategy


class DecisionKind(enum.StrEnum):
    FOV = TargetKind.FOV.value
    FORWARD = TargetKind.FORWARD.value
    BACKWARD = TargetKind.BACKWARD.value
    FALLBACK = TargetKind.FALLBACK.value
    FRONTIER = "frontier"
    LOOK = "look"  # (ours) turn on the spot towards a heading not yet looked at from here
    PARALLAX = "parallax"  # (ours) a sideways step at the heading after a far look
    STATIC = "static"
    NONE = "none"  # nothing safe to do (or the static path is finished): hover


@dataclass(frozen=True, slots=True)
class Decision:
    kind: DecisionKind
    x: float
    y: float
    z: float
    yaw_deg: int  # target orientation, degrees in (-180, 180]
    direction: Direction = Direction.FORWARD
    rot: Rotation = Rotation.ANTICLOCKWISE
    utility: float = math.nan
    orientation: OrientationKind | None = None
    path_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # frontier only

    @property
    def is_action(self) -> bool:
        return self.kind is not DecisionKind.NONE

    def to_strategy(self, header: Header, altitude_m: float) -> Strategy:
        """SENDING_ACTION with the target, or DRONE_HOVERING at the pose when there is none."""
        state = DroneState.SENDING_ACTION if self.is_action else DroneState.DRONE_HOVERING
        return Strategy(header, state, self.x, self.y, self.z, math.radians(self.yaw_deg),
                        altitude_m, self.direction, self.yaw_deg, self.rot)


def signed_deg(deg: float) -> int:
    """Integer degrees wrapped to (-180, 180]."""
    d = round(deg) % 360
    return d - 360 if d > 180 else d


def hover(pose: DronePose) -> Decision:
    return Decision(DecisionKind.NONE, pose.x, pose.y, pose.z, signed_deg(pose.yaw_deg))


def _view_cells(cfg: ExploreConfig, maps: PlanningMaps) -> int | None:
    vr = cfg.orientation.view_range_m
    return None if vr is None else int(vr / maps.geometry.resolution_m)


def _finish(maps, cfg, pose, kind, row, col, deg, **extra) -> Decision:
    """Shared tail: rotation direction (Algorithm 6) from the current cell, translation type."""
    x, y = maps.geometry.centre_of(row, col)
    here = maps.geometry.cell_of(pose.x, pose.y)
    features_on = lines_of_sight_hit(maps.obstacle, maps.table, maps.geometry, here,
                                     _view_cells(cfg, maps))
    rot = rotation_direction(features_on, round(pose.yaw_deg) % 360, deg)
    direction = translation_direction(pose.x, pose.y, pose.yaw, x, y,
                                      cfg.targets.forward_half_angle_deg)
    return Decision(kind, x, y, pose.z, signed_deg(deg), direction, rot, **extra)


def decide_dynamic(maps: PlanningMaps, pose: DronePose, cfg: ExploreConfig) -> Decision:
    """Thesis §5.3.1: target by FFC + utilities, orientation by Algorithm 5 / eq. 5.9 (or
    current +- pi/4 for the fallback), rotation by Algorithm 6."""
    target = choose_target(maps, pose, cfg.targets)
    if target.kind is TargetKind.NONE:
        return hover(pose)
    valid = lines_of_sight_hit(maps.obstacle, maps.table, maps.geometry,
                               (target.row, target.col), _view_cells(cfg, maps))
    if target.kind is TargetKind.FALLBACK:
        deg = fallback_orientation(valid, pose.yaw_deg, cfg.targets.fallback_yaw_offset_deg,
                                   cfg.raycast.fov_deg / 2.0)
        okind = None
    else:
        o = cfg.orientation
        good = good_orientations(valid, o.half_window_deg, o.occlusion_ratio)
        deg, okind = choose_orientation(valid, good, pose.yaw_deg)
    return _finish(maps, cfg, pose, DecisionKind(target.kind.value), target.row, target.col,
                   deg, utility=target.utility, orientation=okind)


def unlooked_heading(view_poses: np.ndarray, pose: DronePose, radius_m: float,
                     sector_deg: float) -> float | None:
    """(ours) The nearest heading (deg, a sector centre) that no camera view taken within
    ``radius_m`` of here looked along, or None when every sector was covered. ``view_poses``
    (N, 3): x, y, yaw (rad) of earlier views."""
    n = max(1, round(360.0 / sector_deg))
    seen = np.zeros(n, dtype=bool)
    seen[0] = True  # the heading it looks along now
    if len(view_poses):
        near = np.hypot(view_poses[:, 0] - pose.x, view_poses[:, 1] - pose.y) <= radius_m
        yaws = np.degrees(view_poses[near, 2]) - pose.yaw_deg
        seen[np.rint(np.mod(yaws, 360.0) / (360.0 / n)).astype(int) % n] = True
    if seen.all():
        return None
    order = sorted(range(n), key=lambda k: min(k, n - k))  # nearest to the current heading
    k = next(k for k in order if not seen[k])
    return pose.yaw_deg + math.remainder(k * 360.0 / n, 360.0)


def decide_look(view_poses: np.ndarray, pose: DronePose, radius_m: float = 0.5,
                sector_deg: float = 45.0) -> Decision:
    """Turn on the spot to an unlooked heading (no translation: nothing unproven is crossed);
    hover if every heading was looked at from here."""
    deg = unlooked_heading(view_poses, pose, radius_m, sector_deg)
    if deg is None:
        return hover(pose)
    d = signed_deg(deg)
    turn = signed_deg(d - pose.yaw_deg)
    rot = Rotation.ANTICLOCKWISE if turn >= 0 else Rotation.CLOCKWISE
    return Decision(DecisionKind.LOOK, pose.x, pose.y, pose.z, d, Direction.FORWARD, rot)


def decide_frontier(
    maps: PlanningMaps, unknown: np.ndarray, pose: DronePose, cfg: ExploreConfig,
    far_excluded: np.ndarray | None = None,
    on_far: Callable[[FrontierPlan], None] | None = None,
) -> Decision:
    """Nearest-frontier baseline: go to the frontier, look towards its unknown side. With
    ``far_excluded`` also from afar (``frontier.far_view_m``); ``on_far(plan)`` is told of
    a far look (its goal cell, heading and the frontier cell looked at)."""
    start = maps.geometry.cell_of(pose.x, pose.y)
    if not maps.geometry.inside(*start):
        return hover(pose)
    t = cfg.targets
    # the dynamic strategy's fallback (far looks on) flies its paths with the FFC rays'
    # clearance and may end them in an arm of the room (fallback_goal_clearance_m); the
    # baseline keeps its single clearance for paths and goals
    fb = far_excluded is not None
    plan = nearest_frontier(maps, unknown, start, cfg.frontier, t.unknown_clearance_m,
                            t.path_unknown_clearance_m, far_excluded,
                            t.path_clearance_m if fb else None,
                            cfg.frontier.fallback_goal_clearance_m if fb else None)
    if plan is None:
        return hover(pose)
    if plan.far and on_far is not None:
        on_far(plan)
    path = np.array([maps.geometry.centre_of(r, c) for r, c in plan.path_cells]).reshape(-1, 2)
    return _finish(maps, cfg, pose, DecisionKind.FRONTIER, plan.row, plan.col, plan.look_deg,
                   utility=-plan.path_length_m, path_xy=path)


def decide_parallax(maps: PlanningMaps, pose: DronePose, cfg: ExploreConfig) -> Decision:
    """(ours, issue 11) After a look at a frontier from afar: a sideways step of
    ``frontier.parallax_step_m`` at the same heading, to whichever side is navigable (left
    first), so that the floor view gets two frames of the looked-at floor with a baseline
    (a turn on the spot has none and proves nothing). Hover if neither side is clear."""
    geo, t = maps.geometry, cfg.targets
    step = cfg.frontier.parallax_step_m
    if step <= 0:
        return hover(pose)
    here = geo.cell_of(pose.x, pose.y)
    if not geo.inside(*here):
        return hover(pose)
    ok = (maps.known_free | maps.visited) & ~maps.obstacle
    obj0, unk0 = maps.dist_obj_m[here], maps.dist_unk_m[here]
    lx, ly = -math.sin(pose.yaw), math.cos(pose.yaw)
    n = max(2, math.ceil(step / (geo.resolution_m / 2)))
    for side in (1.0, -1.0):
        k = np.linspace(0.0, step, n + 1)[1:]
        xs, ys = pose.x + side * lx * k, pose.y + side * ly * k
        rr, cc = geo.cells_of(np.column_stack([xs, ys])).T
        if not geo.inside(rr, cc).all():
            continue
        if (ok[rr, cc].all()
                and (maps.dist_obj_m[rr, cc] >= min(t.path_clearance_m, obj0)).all()
                and (maps.dist_unk_m[rr, cc] >= min(t.path_unknown_clearance_m, unk0)).all()):
            x, y = float(xs[-1]), float(ys[-1])
            return Decision(DecisionKind.PARALLAX, x, y, pose.z, signed_deg(pose.yaw_deg),
                            translation_direction(pose.x, pose.y, pose.yaw, x, y,
                                                  t.forward_half_angle_deg))
    return hover(pose)
