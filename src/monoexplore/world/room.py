"""Room model (DESIGN.md §2, schema version 1): a floor polygon extruded to a ceiling, with
box and cylinder obstacles extruded from the floor. World frame: x east, y north, z up, metres.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class Texture(enum.StrEnum):
    PLAIN = "plain"
    POSTER = "poster"
    WOOD = "wood"
    BRICK = "brick"
    FABRIC = "fabric"
    CARPET = "carpet"
    CONCRETE = "concrete"
    BOOKSHELF = "bookshelf"

    @property
    def has_features(self) -> bool:
        """A ``plain`` surface is uniform colour: nothing for a feature detector to find."""
        return self is not Texture.PLAIN


@dataclass(frozen=True)
class WallOverride:
    edge: int
    texture: Texture


@dataclass(frozen=True)
class BoxObstacle:
    center: tuple[float, float]
    size: tuple[float, float]  # full extents along the box's own x and y, m
    height: float
    yaw: float
    texture: Texture

    def corners(self) -> list[tuple[float, float]]:
        """Footprint corners, counter-clockwise, world frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        return [(self.center[0] + c * x - s * y, self.center[1] + s * x + c * y) for x, y in local]


@dataclass(frozen=True)
class CylinderObstacle:
    center: tuple[float, float]
    radius: float
    height: float
    texture: Texture


Obstacle = BoxObstacle | CylinderObstacle


@dataclass(frozen=True)
class StartPose:
    position: tuple[float, float]
    yaw: float


@dataclass(frozen=True)
class Lighting:
    ambient: float = 0.5
    directional: float = 0.5


@dataclass(frozen=True)
class Room:
    name: str
    ceiling: float
    outline: tuple[tuple[float, float], ...]  # CCW, closed implicitly
    wall_texture: Texture
    floor_texture: Texture
    ceiling_texture: Texture
    start: StartPose
    walls: tuple[WallOverride, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    lighting: Lighting = Lighting()
    version: int = 1

    @property
    def n_edges(self) -> int:
        return len(self.outline)

    def edge(self, i: int) -> tuple[tuple[float, float], tuple[float, float]]:
        """Edge i joins outline[i] -> outline[i + 1] (wrapping)."""
        return self.outline[i], self.outline[(i + 1) % len(self.outline)]

    def edge_texture(self, i: int) -> Texture:
        for w in self.walls:
            if w.edge == i:
                return w.texture
        return self.wall_texture

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the outline."""
        xs = [p[0] for p in self.outline]
        ys = [p[1] for p in self.outline]
        return min(xs), min(ys), max(xs), max(ys)
