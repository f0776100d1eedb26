"""Exact 2-D/3-D geometry of a room: polygons, footprints and distances to surfaces.

Vectorised NumPy over query points. A wall is the vertical face over one outline edge, from
the floor (z = 0) to the ceiling; an obstacle is a solid prism (box or cylinder footprint) from
the floor to its height. Distances are unsigned (0 inside a solid). World frame, metres.
"""

from __future__ import annotations

import numpy as np

from monoexplore.world.room import BoxObstacle, CylinderObstacle, Obstacle, Room


def as_points(points: object, dim: int, name: str = "points") -> np.ndarray:
    """``points`` as a float (N, dim) array; a single point (dim,) becomes (1, dim)."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{name} must have shape (N, {dim}), got {arr.shape}")
    return arr


def signed_area(polygon: object) -> float:
    """Shoelace formula: positive for a counter-clockwise polygon, m^2."""
    p = as_points(polygon, 2, "polygon")
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def point_in_polygon(points: object, polygon: object) -> np.ndarray:
    """Crossing-number test (even-odd rule) for every point; returns bool (N,).

    Points exactly on the boundary may go either way; use :func:`distance_to_segments` with a
    tolerance where that matters.
    """
    p = as_points(points, 2)
    a = as_points(polygon, 2, "polygon")
    b = np.roll(a, -1, axis=0)
    px, py = p[:, 0:1], p[:, 1:2]
    straddles = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    dy = np.where(b[:, 1] == a[:, 1], 1.0, b[:, 1] - a[:, 1])
    x_cross = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / dy
    crossings = np.count_nonzero(straddles & (px < x_cross), axis=1)
    return (crossings % 2) == 1


def polygon_edges(polygon: object) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (E, 2) of the closed polygon's edges; edge i is p[i] -> p[i+1]."""
    a = as_points(polygon, 2, "polygon")
    return a, np.roll(a, -1, axis=0)


def distance_to_segments(points: object, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean 2-D distance from each point to each segment a[j] -> b[j]; returns (N, E)."""
    p = as_points(points, 2)
    ab = b - a
    len2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(ap * ab[None, :, :], axis=2) / len2, 0.0, 1.0)
    closest = a[None, :, :] + t[..., None] * ab[None, :, :]
    return np.linalg.norm(p[:, None, :] - closest, axis=2)


def orientation(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Sign of the 2-D cross product (q - p) x (r - p), elementwise."""
    cross = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
        r[..., 0] - p[..., 0]
    )
    return np.sign(cross)


def _on_segment(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """For collinear p, q, r: is r within the bounding box of segment p-q?"""
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    return np.all((r >= lo) & (r <= hi), axis=-1)


def segments_intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray):
    """Do closed segments p1-p2 and q1-q2 share a point (touching counts)? Broadcasts."""
    o1, o2 = orientation(p1, p2, q1), orientation(p1, p2, q2)
    o3, o4 = orientation(q1, q2, p1), orientation(q1, q2, p2)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & _on_segment(p1, p2, q1))
        | ((o2 == 0) & _on_segment(p1, p2, q2))
        | ((o3 == 0) & _on_segment(q1, q2, p1))
        | ((o4 == 0) & _on_segment(q1, q2, p2))
    )
    return proper | touch


def segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray):
    """Do segments p1-p2 and q1-q2 cross properly (interiors intersect at one point; touching
    and collinear overlap do not count)? Broadcasts."""
    o1, o2 = orientation(p1, p2, q1), orientation(p1, p2, q2)
    o3, o4 = orientation(q1, q2, p1), orientation(q1, q2, p2)
    return (o1 * o2 < 0) & (o3 * o4 < 0)


def self_intersection(polygon: object) -> tuple[int, int] | None:
    """First pair of edges (i, j) of the closed polygon that meet other than at their shared
    vertex (including an adjacent pair folding back on itself), or None if the polygon is simple.
    """
    a, b = polygon_edges(polygon)
    n = len(a)
    i, j = np.triu_indices(n, k=1)
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    hit = np.zeros(len(i), dtype=bool)
    far = ~adjacent
    hit[far] = segments_intersect(a[i[far]], b[i[far]], a[j[far]], b[j[far]])
    # Adjacent edges share one vertex; they overlap only if they are collinear and fold back.
    d1, d2 = b[i] - a[i], b[j] - a[j]
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    dot = np.sum(d1 * d2, axis=1)
    hit |= adjacent & (cross == 0) & (dot < 0)
    if not np.any(hit):
        return None
    k = int(np.argmax(hit))
    return int(i[k]), int(j[k])


def polygon_self_intersects(polygon: object) -> bool:
    """True if any two edges of the closed polygon meet other than at a shared vertex."""
    return self_intersection(polygon) is not None


def footprint_polygon(obstacle: BoxObstacle) -> np.ndarray:
    """The box footprint corners (4, 2), counter-clockwise."""
    return np.asarray(obstacle.corners(), dtype=float)


def footprint_contains(obstacle: Obstacle, xy: object) -> np.ndarray:
    """Is each 2-D point inside (or on the boundary of) the obstacle footprint? bool (N,)."""
    return footprint_distance(obstacle, xy) <= 1e-12


def footprint_distance(obstacle: Obstacle, xy: object) -> np.ndarray:
    """2-D distance from each point to the obstacle footprint (0 inside); (N,)."""
    p = as_points(xy, 2, "xy")
    if isinstance(obstacle, CylinderObstacle):
        d = np.linalg.norm(p - np.asarray(obstacle.center), axis=1) - obstacle.radius
        return np.maximum(d, 0.0)
    # Box: express the points in the box frame, then distance to an axis-aligned rectangle.
    c, s = np.cos(obstacle.yaw), np.sin(obstacle.yaw)
    rel = p - np.asarray(obstacle.center)
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)
    half = np.asarray(obstacle.size) / 2.0
    excess = np.maximum(np.abs(local) - half, 0.0)
    return np.linalg.norm(excess, axis=1)


def footprint_inside(obstacle: Obstacle, polygon: object, tol: float = 1e-9) -> bool:
    """Is the obstacle footprint inside the closed polygon (touching the boundary is fine)?"""
    a, b = polygon_edges(polygon)
    if isinstance(obstacle, CylinderObstacle):
        wall_d = distance_to_segments(obstacle.center, a, b).min()
        inside = point_in_polygon(obstacle.center, polygon)[0]
        return bool(inside and wall_d >= obstacle.radius - tol)
    corners = footprint_polygon(obstacle)
    on_wall = distance_to_segments(corners, a, b).min(axis=1) <= tol
    if not np.all(point_in_polygon(corners, polygon) | on_wall):
        return False
    # A concave polygon can still cut into the box: then one of its vertices lies strictly
    # inside the box or one of its edges properly crosses a box edge.
    c, s = np.cos(obstacle.yaw), np.sin(obstacle.yaw)
    rel = a - np.asarray(obstacle.center)
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)
    if np.any(np.all(np.abs(local) < np.asarray(obstacle.size) / 2 - tol, axis=1)):
        return False
    c0, c1 = polygon_edges(corners)
    return not np.any(segments_cross(c0[:, None], c1[:, None], a[None], b[None]))


def interval_distance(z: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Distance from each z to the closed interval [lo, hi]."""
    return np.maximum(np.maximum(lo - z, z - hi), 0.0)


def distance_to_walls(room: Room, points: object) -> np.ndarray:
    """Exact 3-D distance from each point (N, 3) to the nearest wall face (edge x [0, ceiling]).

    Distance to a product set segment x interval is sqrt(d_xy^2 + d_z^2) (the metric separates).
    """
    p = as_points(points, 3)
    a, b = polygon_edges(room.outline)
    d_xy = np.min(distance_to_segments(p[:, :2], a, b), axis=1)
    d_z = interval_distance(p[:, 2], 0.0, room.ceiling)
    return np.hypot(d_xy, d_z)


def distance_to_obstacle(obstacle: Obstacle, points: object) -> np.ndarray:
    """Exact 3-D distance from each point (N, 3) to the obstacle solid (footprint x [0, h])."""
    p = as_points(points, 3)
    d_xy = footprint_distance(obstacle, p[:, :2])
    d_z = interval_distance(p[:, 2], 0.0, obstacle.height)
    return np.hypot(d_xy, d_z)


def distance_to_surfaces(room: Room, points: object) -> np.ndarray:
    """Exact 3-D distance from each point (N, 3) to the nearest wall face or obstacle solid
    (floor and ceiling are not counted); (N,)."""
    p = as_points(points, 3)
    best = distance_to_walls(room, p)
    for obstacle in room.obstacles:
        best = np.minimum(best, distance_to_obstacle(obstacle, p))
    return best


def clearance_2d(room: Room, xy: object) -> np.ndarray:
    """2-D distance from each floor point (N, 2) to the nearest wall line or obstacle footprint,
    whatever the obstacle's height; (N,)."""
    p = as_points(xy, 2, "xy")
    a, b = polygon_edges(room.outline)
    best = np.min(distance_to_segments(p, a, b), axis=1)
    for obstacle in room.obstacles:
        best = np.minimum(best, footprint_distance(obstacle, p))
    return best


def surface_height_below(room: Room, xy: object) -> np.ndarray:
    """Height of the highest surface directly below each point (N, 2): an obstacle's top if the
    point is over its footprint (boundary included), else the floor, 0.0. (N,) metres."""
    p = as_points(xy, 2, "xy")
    height = np.zeros(len(p))
    for obstacle in room.obstacles:
        over = footprint_contains(obstacle, p)
        height = np.where(over, np.maximum(height, obstacle.height), height)
    return height
