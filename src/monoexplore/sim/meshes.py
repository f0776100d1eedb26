"""Visual surface meshes of a room, with texture coordinates in metres.

Every surface (each wall edge, the floor, the ceiling, each face of a box obstacle, the side and
top of a cylinder) is one :class:`SurfaceMesh`: a triangle mesh whose front side (counter-
clockwise winding, OpenGL/MuJoCo back-face culling) faces where the camera can be -- walls and
the ceiling face into the room, obstacle faces face out. Texture coordinates are physical:
``uv_m[:, 0]`` runs left to right and ``uv_m[:, 1]`` top to bottom *as seen from the front*,
in metres, over a ``width_m`` x ``height_m`` rectangle, so a texture generated at a fixed
texels-per-metre scale appears at its true size, unmirrored and upright.

World frame: x east, y north, z up, metres. Pure NumPy, no MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monoexplore.world.room import BoxObstacle, CylinderObstacle, Room, Texture


@dataclass(frozen=True)
class SurfaceMesh:
    """One textured surface. ``surface_id`` is stable (used to seed its texture)."""

    surface_id: str
    kind: str  # wall | floor | ceiling | obstacle
    texture: Texture
    vertices: np.ndarray  # (N, 3) world frame
    normals: np.ndarray  # (N, 3) unit, pointing to the visible side
    uv_m: np.ndarray  # (N, 2) metres from the top-left corner seen from the front
    faces: np.ndarray  # (M, 3) int, counter-clockwise seen from the front
    width_m: float
    height_m: float


def _cross2(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _inside_triangle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    return _cross2(a, b, p) >= 0 and _cross2(b, c, p) >= 0 and _cross2(c, a, p) >= 0


def triangulate_polygon(polygon: np.ndarray) -> np.ndarray:
    """Ear-clipping triangulation of a simple counter-clockwise polygon (N, 2) -> (N-2, 3)
    vertex indices, each triangle counter-clockwise. O(N^3) worst case; rooms have few
    corners."""
    pts = np.asarray(polygon, dtype=float)
    idx = list(range(len(pts)))
    tris: list[tuple[int, int, int]] = []
    while len(idx) > 3:
        for k in range(len(idx)):
            i, j, m = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            if _cross2(pts[i], pts[j], pts[m]) <= 1e-12:
                continue  # reflex or degenerate corner: not an ear
            others = (q for q in idx if q not in (i, j, m))
            if any(_inside_triangle(pts[q], pts[i], pts[j], pts[m]) for q in others):
                continue
            tris.append((i, j, m))
            del idx[k]
            break
        else:
            raise ValueError("polygon is not simple and counter-clockwise: no ear found")
    tris.append((idx[0], idx[1], idx[2]))
    return np.asarray(tris, dtype=np.int32)


def vertical_quad(
    surface_id: str,
    kind: str,
    texture: Texture,
    left: np.ndarray,
    right: np.ndarray,
    z0: float,
    z1: float,
) -> SurfaceMesh:
    """A vertical rectangle between floor points ``left`` and ``right`` (as seen from its front)
    and heights ``z0 < z1``; the front normal is ``(right - left) x z``."""
    left, right = np.asarray(left, dtype=float), np.asarray(right, dtype=float)
    width = float(np.linalg.norm(right - left))
    d = (right - left) / width
    normal = np.array([d[1], -d[0], 0.0])
    # 0 top-left, 1 top-right, 2 bottom-right, 3 bottom-left (seen from the front)
    verts = np.array([[*left, z1], [*right, z1], [*right, z0], [*left, z0]], dtype=float)
    height = z1 - z0
    uv = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    faces = np.array([[0, 3, 2], [0, 2, 1]], dtype=np.int32)
    return SurfaceMesh(
        surface_id, kind, texture, verts, np.tile(normal, (4, 1)), uv, faces, width, height
    )


def horizontal_polygon(
    surface_id: str,
    kind: str,
    texture: Texture,
    polygon: np.ndarray,
    z: float,
    facing_up: bool,
    u_axis: np.ndarray | None = None,
) -> SurfaceMesh:
    """A horizontal polygon (counter-clockwise seen from above) at height ``z``.

    Seen from the front with north (or the polygon's ``u_axis`` rotated +90 deg) at the top:
    from above ``u`` runs along ``u_axis`` (default +x); from below it runs against it, so the
    texture is not mirrored either way.
    """
    poly = np.asarray(polygon, dtype=float)
    ux = np.array([1.0, 0.0]) if u_axis is None else np.asarray(u_axis, dtype=float)
    vy = np.array([-ux[1], ux[0]])  # "up" on the surface, seen from above
    a, b = poly @ ux, poly @ vy
    u = (a - a.min()) if facing_up else (a.max() - a)
    v = b.max() - b
    tris = triangulate_polygon(poly)
    faces = tris if facing_up else tris[:, ::-1].copy()
    n = len(poly)
    verts = np.column_stack([poly, np.full(n, z)])
    normal = np.array([0.0, 0.0, 1.0 if facing_up else -1.0])
    return SurfaceMesh(
        surface_id,
        kind,
        texture,
        verts,
        np.tile(normal, (n, 1)),
        np.column_stack([u, v]),
        faces,
        float(np.ptp(a)),
        float(np.ptp(b)),
    )


def wall_surface(room: Room, i: int) -> SurfaceMesh:
    """Wall over outline edge i, facing into the room (the outline is counter-clockwise, so
    from inside ``outline[i + 1]`` is on the left and ``outline[i]`` on the right)."""
    p0, p1 = room.edge(i)
    return vertical_quad(
        f"wall_{i}", "wall", room.edge_texture(i), np.array(p1), np.array(p0), 0.0, room.ceiling
    )


def box_surfaces(j: int, box: BoxObstacle) -> list[SurfaceMesh]:
    """Four outward-facing sides (``side_k`` spans footprint corner k -> k+1) and the top."""
    corners = np.asarray(box.corners(), dtype=float)
    tex = box.texture
    sides = [
        vertical_quad(
            f"obstacle_{j}_side_{k}",
            "obstacle",
            tex,
            corners[k],
            corners[(k + 1) % 4],
            0.0,
            box.height,
        )
        for k in range(4)
    ]
    u_axis = np.array([math.cos(box.yaw), math.sin(box.yaw)])
    top = horizontal_polygon(
        f"obstacle_{j}_top", "obstacle", tex, corners, box.height, True, u_axis
    )
    return [*sides, top]


def cylinder_segments(radius: float, max_sagitta_m: float = 5e-4) -> int:
    """Number of side facets so that the chord deviates from the circle by < ``max_sagitta_m``."""
    half_angle = math.acos(max(-1.0, 1.0 - max_sagitta_m / radius))
    return int(min(256, max(16, math.ceil(math.pi / max(half_angle, 1e-6)))))


def cylinder_surfaces(j: int, cyl: CylinderObstacle) -> list[SurfaceMesh]:
    """Outward side (``u`` = arc length from angle 0, counter-clockwise, i.e. left to right seen
    from outside; seam at angle 0) and the top disk."""
    n = cylinder_segments(cyl.radius)
    theta = np.linspace(0.0, 2 * math.pi, n + 1)
    ring = np.column_stack([np.cos(theta), np.sin(theta)])
    c = np.asarray(cyl.center, dtype=float)
    xy = c + cyl.radius * ring
    h = cyl.height
    verts = np.vstack(
        [np.column_stack([xy, np.full(n + 1, h)]), np.column_stack([xy, np.zeros(n + 1)])]
    )
    normals = np.vstack([np.column_stack([ring, np.zeros(n + 1)])] * 2)
    arc = cyl.radius * theta
    uv = np.vstack(
        [np.column_stack([arc, np.zeros(n + 1)]), np.column_stack([arc, np.full(n + 1, h)])]
    )
    k = np.arange(n)
    top, bot = k, k + n + 1
    faces = np.vstack(
        [np.column_stack([top, bot, bot + 1]), np.column_stack([top, bot + 1, top + 1])]
    )
    side = SurfaceMesh(
        f"obstacle_{j}_side",
        "obstacle",
        cyl.texture,
        verts,
        normals,
        uv,
        faces.astype(np.int32),
        float(2 * math.pi * cyl.radius),
        float(h),
    )
    top_disk = horizontal_polygon(f"obstacle_{j}_top", "obstacle", cyl.texture, xy[:-1], h, True)
    return [side, top_disk]


def room_surfaces(room: Room) -> list[SurfaceMesh]:
    """Every visual surface of the room: walls, floor, ceiling, obstacle faces."""
    outline = np.asarray(room.outline, dtype=float)
    out = [wall_surface(room, i) for i in range(room.n_edges)]
    out.append(horizontal_polygon("floor", "floor", room.floor_texture, outline, 0.0, True))
    out.append(
        horizontal_polygon("ceiling", "ceiling", room.ceiling_texture, outline, room.ceiling, False)
    )
    for j, ob in enumerate(room.obstacles):
        if isinstance(ob, BoxObstacle):
            out.extend(box_surfaces(j, ob))
        else:
            out.extend(cylinder_surfaces(j, ob))
    return out
