"""Parameters of the procedural room distribution (``world/generator.py``; docs/world.md,
"Generated rooms"). Every length is in metres, every angle in radians, every ``*_prob`` a
probability; a ``(lo, hi)`` pair is a uniform range unless said otherwise."""

from __future__ import annotations

import math
from dataclasses import dataclass

from monoexplore.world.gen_outline import SHAPES
from monoexplore.world.loader import HULL_RADIUS_M
from monoexplore.world.room import Texture

Range = tuple[float, float]


@dataclass(frozen=True)
class ObstacleCategory:
    """One kind of furniture. A box is ``long_m`` along its own x and ``short_m`` (at most
    the long side) along y; a cylinder has ``radius_m``. ``height_m`` None = floor to ceiling.
    Texture: ``plain`` with ``plain_prob``, else uniform over ``textures``."""

    name: str
    weight: float  # share of the obstacles drawn
    kind: str  # "box" or "cylinder"
    height_m: Range | None
    long_m: Range = (0.0, 0.0)
    short_m: Range = (0.0, 0.0)
    radius_m: Range = (0.0, 0.0)
    plain_prob: float = 0.5
    textures: tuple[str, ...] = ("wood",)
    against_wall_prob: float = 0.0  # boxes only: long side along a wall, 2 mm off it


DEFAULT_CATEGORIES: tuple[ObstacleCategory, ...] = (
    ObstacleCategory("low", 0.22, "box", (0.3, 0.7), long_m=(0.5, 2.1), short_m=(0.4, 1.6),
                     plain_prob=0.5, textures=("wood", "fabric", "concrete"),
                     against_wall_prob=0.4),  # coffee tables, beds, benches, sofas
    ObstacleCategory("desk", 0.22, "box", (0.7, 0.8), long_m=(0.8, 2.0), short_m=(0.6, 1.0),
                     plain_prob=0.3, textures=("wood", "concrete"), against_wall_prob=0.5),
    ObstacleCategory("counter", 0.16, "box", (0.9, 1.3), long_m=(0.8, 2.4), short_m=(0.4, 0.8),
                     plain_prob=0.6, textures=("wood", "concrete", "brick"),
                     against_wall_prob=0.6),  # counters, sideboards, reception desks
    ObstacleCategory("tall", 0.16, "box", (1.6, 2.2), long_m=(0.6, 2.0), short_m=(0.3, 0.6),
                     plain_prob=0.3, textures=("bookshelf", "wood", "concrete"),
                     against_wall_prob=0.75),  # cabinets, shelves, wardrobes
    ObstacleCategory("pillar", 0.08, "cylinder", None, radius_m=(0.15, 0.4), plain_prob=0.4,
                     textures=("concrete",)),
    ObstacleCategory("stool", 0.16, "cylinder", (0.4, 0.8), radius_m=(0.15, 0.25),
                     plain_prob=0.4, textures=("wood", "fabric")),
)  # fmt: skip

WALL_TEXTURES = ("poster", "wood", "brick", "fabric", "concrete", "bookshelf")


@dataclass(frozen=True)
class RoomGenConfig:
    """The distribution of :func:`monoexplore.world.generator.generate_room`."""

    shape_probs: tuple[tuple[str, float], ...] = (
        ("rectangle", 0.35), ("L", 0.25), ("T", 0.2), ("U", 0.2))  # fmt: skip
    across_m: Range = (4.0, 16.0)  # outline diameter, uniform
    aspect: Range = (0.3, 1.0)  # short / long side of the bounding box
    min_feature_m: float = 1.6  # narrowest arm or notch of an L, T or U
    min_room_width_m: float = 2.4  # narrowest rectangle (the start needs 2 x 1 m)
    rotated_prob: float = 0.5  # turned by a uniform angle; else a multiple of 90 degrees
    outline_attempts: int = 30  # redraws of the shape's proportions before a rectangle
    ceiling_m: Range = (2.4, 3.5)
    plain_wall_fraction: Range = (0.0, 0.7)  # of the total wall length
    wall_textures: tuple[str, ...] = WALL_TEXTURES
    floor_textures: tuple[str, ...] = ("carpet", "wood", "concrete")
    ceiling_texture_probs: tuple[tuple[str, float], ...] = (("plain", 0.6), ("concrete", 0.4))
    ambient: Range = (0.0, 1.0)
    directional: Range = (0.0, 1.0)
    total_light: Range = (0.4, 1.6)  # ambient + directional (the floor's brightness)
    obstacles_per_m2: Range = (0.0, 1.0 / 6.0)  # density; count = density x area, rounded
    max_obstacles: int = 40
    categories: tuple[ObstacleCategory, ...] = DEFAULT_CATEGORIES
    aligned_yaw_prob: float = 0.7  # free-standing box parallel to the room's walls
    attempts_per_obstacle: int = 20  # redraws of a rejected obstacle before it is dropped
    start_clearance_m: float = 1.0  # from every wall and obstacle footprint
    wall_gap_m: float = 0.05  # free-standing obstacles keep this far from every wall
    obstacle_gap_m: float = 0.05  # between two obstacles' footprints
    hull_radius_m: float = HULL_RADIUS_M
    passage_margin_m: float = 0.3  # configuration space = free space eroded by hull + margin
    grid_m: float = 0.1  # raster of the connectivity check

    def __post_init__(self) -> None:
        ranges = ("across_m", "aspect", "ceiling_m", "plain_wall_fraction", "ambient",
                  "directional", "total_light", "obstacles_per_m2")  # fmt: skip
        for name in ranges:
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
                raise ValueError(f"RoomGenConfig.{name}: need 0 <= lo <= hi, got {(lo, hi)}")
        _check_probs("shape_probs", self.shape_probs, SHAPES)
        _check_probs("ceiling_texture_probs", self.ceiling_texture_probs, tuple(Texture))
        _check_probs("categories", tuple((c.name, c.weight) for c in self.categories), None)
        textures = (*self.wall_textures, *self.floor_textures,
                    *(t for c in self.categories for t in c.textures))  # fmt: skip
        for t in textures:
            Texture(t)  # ValueError for an unknown name
        if self.across_m[0] < self.min_room_width_m * math.sqrt(2.0):
            raise ValueError("RoomGenConfig.across_m: rooms must fit a min_room_width_m square")

    @property
    def passage_radius_m(self) -> float:
        """Clearance the hull centre needs: hull radius + margin (0.56 m by default)."""
        return self.hull_radius_m + self.passage_margin_m


def _check_probs(name: str, pairs, known) -> None:
    total = sum(p for _, p in pairs)
    if any(p < 0 for _, p in pairs) or not math.isclose(total, 1.0, abs_tol=1e-9):
        raise ValueError(f"RoomGenConfig.{name}: weights must be >= 0 and sum to 1, got {total}")
    for key, _ in pairs:
        if known is not None and key not in known:
            raise ValueError(f"RoomGenConfig.{name}: unknown {key!r} (known: {list(known)})")
