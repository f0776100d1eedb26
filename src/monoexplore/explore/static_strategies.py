"""Static exploration paths for comparison (thesis §5.3, Fig. 5.7).

Each is a fixed list of waypoints anchored at the start pose: ``circle`` (turn, then step along
the new heading: a regular polygon back to the start), ``star`` (couples of forward step after
a -45 deg turn and backward step to the start) and ``double_half_star`` (a star's left half,
then its right half). ``square`` is not the thesis's: tum_ardrone's 1 m square, the path
``bench control`` flies through the mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from monoexplore.errors import ConfigError
from monoexplore.explore.config import StaticConfig, StrategyKind
from monoexplore.explore.grid import DronePose
from monoexplore.explore.rescale import rescale_points
from monoexplore.messages import Direction, Rotation


@dataclass(frozen=True, slots=True)
class Waypoint:
    x: float
    y: float
    yaw: float  # rad
    direction: Direction
    rot: Rotation


def _turns(cfg: StaticConfig) -> int:
    return max(1, round(360.0 / cfg.turn_deg))


def circle_path(start: DronePose, cfg: StaticConfig) -> list[Waypoint]:
    """Fig. 5.7 (a): each step turns +turn_deg from the previous heading and moves step_m
    along the new heading; 360/turn_deg steps close the polygon at the start."""
    out, x, y = [], start.x, start.y
    for k in range(1, _turns(cfg) + 1):
        h = start.yaw + math.radians(k * cfg.turn_deg)
        x, y = x + cfg.step_m * math.cos(h), y + cfg.step_m * math.sin(h)
        out.append(Waypoint(x, y, h, Direction.FORWARD, Rotation.ANTICLOCKWISE))
    return out


def _star_couple(start: DronePose, h: float, step_m: float, rot: Rotation) -> list[Waypoint]:
    """Turn to ``h`` and step forward, then step back to the start keeping the heading."""
    fx, fy = start.x + step_m * math.cos(h), start.y + step_m * math.sin(h)
    return [Waypoint(fx, fy, h, Direction.FORWARD, rot),
            Waypoint(start.x, start.y, h, Direction.BACKWARD, rot)]


def star_path(start: DronePose, cfg: StaticConfig) -> list[Waypoint]:
    """Fig. 5.7 (b): couples (turn -turn_deg and step forward; step backward to the start)."""
    out: list[Waypoint] = []
    for k in range(1, _turns(cfg) + 1):
        h = start.yaw - math.radians(k * cfg.turn_deg)
        out += _star_couple(start, h, cfg.step_m, Rotation.CLOCKWISE)
    return out


def double_half_star_path(start: DronePose, cfg: StaticConfig) -> list[Waypoint]:
    """Fig. 5.7 (c): the star's couples turning left (+turn_deg) for half a turn, then,
    from the start again, turning right (-turn_deg) for the other half."""
    half = max(1, _turns(cfg) // 2)
    out: list[Waypoint] = []
    for sign, rot in ((1.0, Rotation.ANTICLOCKWISE), (-1.0, Rotation.CLOCKWISE)):
        for k in range(1, half + 1):
            h = start.yaw + sign * math.radians(k * cfg.turn_deg)
            out += _star_couple(start, h, cfg.step_m, rot)
    return out


def square_path(start: DronePose, cfg: StaticConfig) -> list[Waypoint]:
    """(issue 12) tum_ardrone's square for ``bench control``: corners (+s, 0), (+s, +s),
    (0, +s) and the start again, in the map's axes from the start, ``square_laps`` times;
    the heading stays the start's (a pure translation between corners)."""
    s, out = cfg.square_m, []
    for _ in range(cfg.square_laps):
        for dx, dy in ((s, 0.0), (s, s), (0.0, s), (0.0, 0.0)):
            out.append(Waypoint(start.x + dx, start.y + dy, start.yaw, Direction.SHIFT,
                                Rotation.CLOCKWISE))
    return out


_PATHS = {
    StrategyKind.CIRCLE: circle_path,
    StrategyKind.SQUARE: square_path,
    StrategyKind.STAR: star_path,
    StrategyKind.DOUBLE_HALF_STAR: double_half_star_path,
}


class StaticPlan:
    """Steps through a static path, one waypoint per decision; ``None`` when finished."""

    def __init__(self, kind: StrategyKind, start: DronePose, cfg: StaticConfig) -> None:
        if kind not in _PATHS:
            raise ConfigError(f"strategy {kind.value!r} is not a static strategy")
        self.kind = kind
        self.waypoints = _PATHS[kind](start, cfg)
        self.index = 0

    def next(self) -> Waypoint | None:
        if self.index >= len(self.waypoints):
            return None
        wp = self.waypoints[self.index]
        self.index += 1
        return wp

    def rescale(self, fixed: tuple[float, float, float], factor: float) -> None:
        """Waypoints live in the map frame, so they move with the scale (§5.2.4)."""
        xy = np.array([[w.x, w.y] for w in self.waypoints]).reshape(-1, 2)
        xy = rescale_points(xy, fixed[:2], factor)
        self.waypoints = [replace(w, x=float(p[0]), y=float(p[1]))
                          for w, p in zip(self.waypoints, xy, strict=True)]
