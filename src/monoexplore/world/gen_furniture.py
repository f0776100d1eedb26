"""Furniture for the procedural generator (``world/generator.py``): draw obstacles by
category and keep only those that fit.

An obstacle fits if its footprint lies inside the outline, keeps ``wall_gap_m`` from every
wall (or stands against one: long side along the wall, 2 mm off it) and ``obstacle_gap_m``
from every other obstacle, stays ``start_clearance_m`` from the take-off point, and leaves
the configuration space connected (:class:`~monoexplore.world.gen_space.FreeSpace`). A
rejected obstacle is redrawn (same category, new size, place and yaw) up to
``attempts_per_obstacle`` times, then dropped. Every value is rounded (millimetres, 1e-4
rad) *before* it is checked, so what is checked is exactly what the YAML file holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from monoexplore.world import geometry as geo
from monoexplore.world.gen_config import ObstacleCategory, RoomGenConfig
from monoexplore.world.gen_outline import COORD_DECIMALS
from monoexplore.world.gen_space import FreeSpace
from monoexplore.world.room import BoxObstacle, CylinderObstacle, Obstacle, Texture

AGAINST_WALL_GAP_M = 0.002  # "against a wall": off it by this much, so rounding stays inside
YAW_DECIMALS = 4


@dataclass
class Layout:
    """The room so far: outline, take-off point, and the obstacles accepted."""

    outline: np.ndarray  # (E, 2) CCW
    axis_rad: float  # the walls' direction (mod pi/2)
    ceiling_m: float
    start: np.ndarray  # (2,)
    space: FreeSpace
    obstacles: list[Obstacle] = field(default_factory=list)
    categories: list[str] = field(default_factory=list)
    dropped: int = 0


def furnish(rng: np.random.Generator, layout: Layout, cfg: RoomGenConfig) -> Layout:
    """Draw a density, the count (density x floor area, rounded up or down at random so that
    its mean is exactly that), then place each obstacle from its own child generator
    (obstacle k's draws do not depend on how many attempts obstacle k-1 needed)."""
    expected = float(rng.uniform(*cfg.obstacles_per_m2)) * geo.signed_area(layout.outline)
    count = min(math.floor(expected + rng.random()), cfg.max_obstacles)
    weights = np.array([c.weight for c in cfg.categories])
    for child in rng.spawn(count):
        category = cfg.categories[int(child.choice(len(weights), p=weights / weights.sum()))]
        _place_one(child, category, layout, cfg)
    return layout


def _place_one(rng, category: ObstacleCategory, layout: Layout, cfg: RoomGenConfig) -> None:
    for _ in range(cfg.attempts_per_obstacle):
        obstacle, against = _draw(rng, category, layout, cfg)
        if obstacle is not None and _fits(obstacle, against, layout, cfg):
            layout.obstacles.append(obstacle)
            layout.categories.append(category.name)
            return
    layout.dropped += 1


# --- drawing -------------------------------------------------------------------------------


def _draw(rng, cat: ObstacleCategory, layout: Layout, cfg: RoomGenConfig):
    """(obstacle or None, index of the wall it stands against or None)."""
    height = layout.ceiling_m if cat.height_m is None else _mm(rng.uniform(*cat.height_m))
    plain = rng.random() < cat.plain_prob
    texture = Texture.PLAIN if plain else Texture(cat.textures[rng.integers(len(cat.textures))])
    if cat.kind == "cylinder":
        radius = _mm(rng.uniform(*cat.radius_m))
        return CylinderObstacle(_point(_free_point(rng, layout)), radius, height, texture), None
    long = float(rng.uniform(*cat.long_m))
    short = float(rng.uniform(cat.short_m[0], min(cat.short_m[1], long)))
    if rng.random() < cat.against_wall_prob:
        return _against_wall(rng, layout, long, short, height, texture, cfg)
    yaw = _box_yaw(rng, layout, cfg)
    return _box(_free_point(rng, layout), long, short, height, yaw, texture), None


def _free_point(rng, layout: Layout) -> np.ndarray:
    """Uniform over the outline's bounding box (points outside are rejected by the checks)."""
    return rng.uniform(layout.outline.min(axis=0), layout.outline.max(axis=0))


def _box_yaw(rng, layout: Layout, cfg: RoomGenConfig) -> float:
    if rng.random() < cfg.aligned_yaw_prob:
        return layout.axis_rad + 0.5 * math.pi * int(rng.integers(4))
    return float(rng.uniform(-0.5 * math.pi, 0.5 * math.pi))


def _against_wall(rng, layout: Layout, long, short, height, texture, cfg: RoomGenConfig):
    """Long side along a wall long enough for it, at a uniform place along that wall."""
    a, b = geo.polygon_edges(layout.outline)
    lengths = np.linalg.norm(b - a, axis=1)
    ok = lengths >= long + 2 * cfg.wall_gap_m
    if not np.any(ok):
        return None, None
    p = np.where(ok, lengths, 0.0)
    edge = int(rng.choice(len(p), p=p / p.sum()))
    along = (b[edge] - a[edge]) / lengths[edge]
    inward = np.array([-along[1], along[0]])  # left of a CCW edge
    t = rng.uniform(cfg.wall_gap_m + long / 2, lengths[edge] - cfg.wall_gap_m - long / 2)
    centre = a[edge] + t * along + (short / 2 + AGAINST_WALL_GAP_M) * inward
    yaw = math.atan2(along[1], along[0])
    return _box(centre, long, short, height, yaw, texture), edge


def _box(centre, long: float, short: float, height: float, yaw: float, texture) -> BoxObstacle:
    """The rounded box; yaw reduced to [-pi/4, pi/4] by swapping the sides (exactly 0 for a
    box parallel to axis-aligned walls)."""
    k = round(yaw / (0.5 * math.pi))
    size = (short, long) if k % 2 else (long, short)
    yaw = round(yaw - k * 0.5 * math.pi, YAW_DECIMALS) + 0.0
    return BoxObstacle(_point(centre), (_mm(size[0]), _mm(size[1])), height, yaw, texture)


def _mm(x: float) -> float:
    return round(float(x), COORD_DECIMALS) + 0.0


def _point(xy) -> tuple[float, float]:
    return _mm(xy[0]), _mm(xy[1])


# --- checks --------------------------------------------------------------------------------


def _fits(o: Obstacle, against: int | None, layout: Layout, cfg: RoomGenConfig) -> bool:
    """Cheap exact checks first, the connectivity raster last (it commits the obstacle)."""
    if not geo.footprint_inside(o, layout.outline):
        return False
    gaps_ok = wall_gaps(o, layout.outline) >= cfg.wall_gap_m
    if against is not None:
        gaps_ok[against] = True
    if not np.all(gaps_ok):
        return False
    if geo.footprint_distance(o, layout.start)[0] < cfg.start_clearance_m:
        return False
    if any(footprint_gap(o, other) < cfg.obstacle_gap_m for other in layout.obstacles):
        return False
    return layout.space.try_add(o)


def wall_gaps(o: Obstacle, outline: np.ndarray) -> np.ndarray:
    """Distance (E,) from a footprint inside the outline to each wall edge. Between a convex
    footprint and a segment that do not cross, the distance is reached at a box corner or a
    segment end, so corners and wall vertices suffice."""
    a, b = geo.polygon_edges(outline)
    if isinstance(o, CylinderObstacle):
        return geo.distance_to_segments(o.center, a, b)[0] - o.radius
    from_corners = geo.distance_to_segments(geo.footprint_polygon(o), a, b).min(axis=0)
    at_vertices = geo.footprint_distance(o, a)
    return np.minimum(from_corners, np.minimum(at_vertices, np.roll(at_vertices, -1)))


def footprint_gap(o1: Obstacle, o2: Obstacle) -> float:
    """Floor-plane distance between two footprints (0 if they overlap)."""
    if isinstance(o1, CylinderObstacle) and isinstance(o2, CylinderObstacle):
        d = math.dist(o1.center, o2.center) - o1.radius - o2.radius
        return max(d, 0.0)
    if isinstance(o1, CylinderObstacle):
        o1, o2 = o2, o1
    if isinstance(o2, CylinderObstacle):  # o1 is a box
        return max(float(geo.footprint_distance(o1, o2.center)[0]) - o2.radius, 0.0)
    c1, c2 = geo.footprint_polygon(o1), geo.footprint_polygon(o2)
    e1, e2 = geo.polygon_edges(c1), geo.polygon_edges(c2)
    if np.any(geo.segments_intersect(e1[0][:, None], e1[1][:, None], e2[0][None], e2[1][None])):
        return 0.0
    return float(min(geo.footprint_distance(o1, c2).min(), geo.footprint_distance(o2, c1).min()))
