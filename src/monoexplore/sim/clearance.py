"""Fast exact distance from points to a room's walls and obstacles (simulator hot path).

Every wall and obstacle is a vertical *rounded-rectangle prism* standing on the floor: centre
``c`` (2-D), yaw, half extents ``(hx, hy)``, corner radius ``r`` and height ``h``. A wall is a
rectangle of half extents ``(L/2, 0)`` and height = ceiling, a box has ``r = 0`` and a cylinder
has ``hx = hy = 0``, ``r`` = its radius. The exact 3-D distance from a point to the solid is
``hypot(max(|excess| - r, 0), dz)`` with ``excess = max(|R^T (p - c)| - half, 0)`` and ``dz`` the
distance of ``z`` to ``[0, h]`` -- the distance to a product of a 2-D convex set and an interval
separates. This is :func:`monoexplore.world.geometry.distance_to_surfaces` restated as one
vectorised expression over all prisms (about 10x faster for a single point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monoexplore.world.room import BoxObstacle, Room


@dataclass(frozen=True)
class Prisms:
    """K rounded-rectangle prisms as arrays: centre (K, 2), cos/sin of yaw (K,), half extents
    (K, 2), corner radius (K,), height (K,)."""

    center: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    half: np.ndarray
    radius: np.ndarray
    height: np.ndarray


def room_prisms(room: Room) -> Prisms:
    """The walls (one per outline edge) and obstacles of ``room`` as :class:`Prisms`."""
    rows: list[tuple[float, float, float, float, float, float, float]] = []
    for i in range(room.n_edges):
        (x0, y0), (x1, y1) = room.edge(i)
        yaw = float(np.arctan2(y1 - y0, x1 - x0))
        half_len = float(np.hypot(x1 - x0, y1 - y0)) / 2
        rows.append(((x0 + x1) / 2, (y0 + y1) / 2, yaw, half_len, 0.0, 0.0, room.ceiling))
    for ob in room.obstacles:
        if isinstance(ob, BoxObstacle):
            cx, cy = ob.center
            rows.append((cx, cy, ob.yaw, ob.size[0] / 2, ob.size[1] / 2, 0.0, ob.height))
        else:
            cx, cy = ob.center
            rows.append((cx, cy, 0.0, 0.0, 0.0, ob.radius, ob.height))
    a = np.asarray(rows, dtype=float)
    return Prisms(a[:, :2], np.cos(a[:, 2]), np.sin(a[:, 2]), a[:, 3:5], a[:, 5], a[:, 6])


def prism_distances(prisms: Prisms, points: np.ndarray) -> np.ndarray:
    """Exact 3-D distance from each point (N, 3) to each prism solid; (N, K), 0 inside."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    rx = p[:, None, 0] - prisms.center[:, 0]
    ry = p[:, None, 1] - prisms.center[:, 1]
    ex = np.maximum(np.abs(prisms.cos * rx + prisms.sin * ry) - prisms.half[:, 0], 0.0)
    ey = np.maximum(np.abs(prisms.cos * ry - prisms.sin * rx) - prisms.half[:, 1], 0.0)
    d_xy = np.maximum(np.hypot(ex, ey) - prisms.radius, 0.0)
    z = p[:, None, 2]
    d_z = np.maximum(np.maximum(-z, z - prisms.height), 0.0)
    return np.hypot(d_xy, d_z)


def nearest_surface_distance(prisms: Prisms, points: np.ndarray) -> np.ndarray:
    """Distance from each point (N, 3) to the nearest wall or obstacle; (N,)."""
    return prism_distances(prisms, points).min(axis=1)
