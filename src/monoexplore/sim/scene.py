"""The room as a MuJoCo model: textured visual meshes, collision solids, the drone hull, and the
geometry queries the simulator makes at 200 Hz (:class:`~monoexplore.sim.interfaces.SceneQueries`).

Model layout (built with ``mujoco.MjSpec``, textures passed as raw bytes -- no files):

* geom group 0 -- visual meshes, one per surface (:mod:`monoexplore.sim.meshes`), each with its
  own material and texture from :func:`monoexplore.world.textures.generate_texture` at the
  physical scale ``texels_per_m``; no collisions (``contype = conaffinity = 0``).
* geom group 3 -- static collision solids (``conaffinity = 1``): one box per wall edge
  (``wall_thickness_m`` thick, outside the room), floor and ceiling slabs, obstacle boxes and
  cylinders. Hidden from the camera; used by ``mj_collision`` and ``mj_ray``.
* geom group 4 -- the drone hull (``contype = 1``), a cylinder of radius 0.26 m (DESIGN.md
  section 6), hidden from the camera. It sits on a free body whose pose is written into
  ``qpos`` (a mocap body would be simpler, but MuJoCo never collides mocap bodies with static
  geometry); the model is never integrated.
* lighting -- the headlight gives ``room.lighting.ambient``; three directional lights from above
  give ``room.lighting.directional`` on the floor and shade each wall by its orientation; no
  shadows, no MSAA.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.errors import MonoexploreError
from monoexplore.sim.clearance import nearest_surface_distance, room_prisms
from monoexplore.sim.interfaces import Contact
from monoexplore.sim.meshes import SurfaceMesh, room_surfaces
from monoexplore.sim.mujoco_gl import mujoco
from monoexplore.world.room import BoxObstacle, Room, Texture
from monoexplore.world.textures import generate_texture, surface_seed

VISUAL_GROUP, COLLISION_GROUP, HULL_GROUP = 0, 3, 4
#: Largest texture side we hand to OpenGL (llvmpipe and every GPU support at least this).
MAX_TEXTURE_SIDE = 8192


@dataclass(frozen=True)
class SceneConfig:
    """Scene-building parameters (the hull after DESIGN.md section 6)."""

    hull_radius_m: float = 0.26
    hull_half_height_m: float = 0.06
    wall_thickness_m: float = 0.5
    #: Replicated border around every texture so mipmapped filtering never wraps round.
    texture_pad_texels: int = 8
    #: A ``plain`` surface has no features, so it is generated at this coarser scale.
    plain_texels_per_m: float = 16.0
    #: Directional lights (see ``_add_lighting``): count, elevation, azimuth of the first.
    n_lights: int = 3
    light_elevation_deg: float = 45.0
    light_azimuth0_deg: float = 20.0
    #: Near clipping distance of the camera (the hull keeps it >= 0.26 m from walls).
    znear_m: float = 0.02


def quat_from_yaw(yaw: float) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion of a rotation by ``yaw`` about +z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def surface_texture(room: Room, surf: SurfaceMesh, texels_per_m: float, cfg: SceneConfig):
    """The surface's texture (H, W, 3) uint8, row 0 = top edge, bordered by ``pad`` replicated
    texels; returns ``(image, pad)``."""
    tpm = (
        min(texels_per_m, cfg.plain_texels_per_m) if surf.texture is Texture.PLAIN else texels_per_m
    )
    seed = surface_seed(room.name, surf.surface_id)
    img = generate_texture(surf.texture, surf.width_m, surf.height_m, seed, tpm)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or min(img.shape[:2]) < 1:
        raise MonoexploreError(
            f"texture for {surf.surface_id} must be a non-empty uint8 RGB image, got "
            f"{img.dtype} {img.shape}"
        )
    pad = cfg.texture_pad_texels
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
    if max(img.shape[:2]) > MAX_TEXTURE_SIDE:
        raise MonoexploreError(
            f"texture for {surf.surface_id} would be {img.shape[1]}x{img.shape[0]} texels "
            f"(> {MAX_TEXTURE_SIDE}); lower texels_per_m (now {texels_per_m})"
        )
    return np.ascontiguousarray(img), pad


def texcoords(surf: SurfaceMesh, tex_w: int, tex_h: int, pad: int) -> np.ndarray:
    """Normalised texture coordinates (N, 2): the surface's ``width_m x height_m`` rectangle
    maps onto the texture inside its ``pad`` border (row 0 of the image = v = 0 = top)."""
    inner_w, inner_h = tex_w - 2 * pad, tex_h - 2 * pad
    u = (pad + surf.uv_m[:, 0] / max(surf.width_m, 1e-9) * inner_w) / tex_w
    v = (pad + surf.uv_m[:, 1] / max(surf.height_m, 1e-9) * inner_h) / tex_h
    return np.column_stack([u, v])


def _add_visual(spec, room: Room, surf: SurfaceMesh, tpm: float, cfg: SceneConfig) -> None:
    img, pad = surface_texture(room, surf, tpm, cfg)
    h, w = img.shape[:2]
    name = surf.surface_id
    tex = spec.add_texture(
        name=f"tex_{name}", type=mujoco.mjtTexture.mjTEXTURE_2D, width=w, height=h, nchannel=3
    )
    tex.colorspace = mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR
    tex.data = img.tobytes()
    mat = spec.add_material(name=f"mat_{name}", specular=0.0, shininess=0.0, reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex_{name}"
    mesh = spec.add_mesh(name=f"mesh_{name}")
    mesh.uservert = surf.vertices.ravel().tolist()
    mesh.usernormal = surf.normals.ravel().tolist()
    mesh.usertexcoord = texcoords(surf, w, h, pad).ravel().tolist()
    mesh.userface = surf.faces.ravel().tolist()
    mesh.userfacetexcoord = surf.faces.ravel().tolist()
    mesh.userfacenormal = surf.faces.ravel().tolist()
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # open surfaces have no volume
    spec.worldbody.add_geom(
        name=f"vis_{name}",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=f"mesh_{name}",
        material=f"mat_{name}",
        contype=0,
        conaffinity=0,
        group=VISUAL_GROUP,
    )


def _add_solid(spec, name: str, gtype, pos, size, yaw: float = 0.0) -> None:
    spec.worldbody.add_geom(
        name=name,
        type=gtype,
        pos=list(pos),
        size=list(size),
        quat=quat_from_yaw(yaw).tolist(),
        contype=0,
        conaffinity=1,
        group=COLLISION_GROUP,
        rgba=[0.5, 0.5, 0.5, 1.0],
    )


def _add_collision(spec, room: Room, cfg: SceneConfig) -> None:
    """Wall boxes outside each edge, floor/ceiling slabs, obstacle solids."""
    t, c = cfg.wall_thickness_m, room.ceiling
    box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
    for i in range(room.n_edges):
        (x0, y0), (x1, y1) = room.edge(i)
        length = math.hypot(x1 - x0, y1 - y0)
        nx, ny = (y1 - y0) / length, -(x1 - x0) / length  # outward normal (CCW outline)
        mid = ((x0 + x1) / 2 + nx * t / 2, (y0 + y1) / 2 + ny * t / 2, c / 2)
        _add_solid(
            spec,
            f"col_wall_{i}",
            box,
            mid,
            (length / 2, t / 2, c / 2 + t),
            math.atan2(y1 - y0, x1 - x0),
        )
    xmin, ymin, xmax, ymax = room.bounds()
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    half = ((xmax - xmin) / 2 + 2 * t, (ymax - ymin) / 2 + 2 * t, t / 2)
    _add_solid(spec, "col_floor", box, (cx, cy, -t / 2), half)
    _add_solid(spec, "col_ceiling", box, (cx, cy, c + t / 2), half)
    for j, ob in enumerate(room.obstacles):
        h = ob.height
        if isinstance(ob, BoxObstacle):
            size = (ob.size[0] / 2, ob.size[1] / 2, h / 2)
            _add_solid(spec, f"col_obstacle_{j}", box, (*ob.center, h / 2), size, ob.yaw)
        else:
            _add_solid(spec, f"col_obstacle_{j}", cyl, (*ob.center, h / 2), (ob.radius, h / 2))


def _add_hull_and_camera(spec, cfg: SceneConfig) -> None:
    # A free body, not a mocap body: MuJoCo never reports contacts of mocap bodies with static
    # geometry. Its pose is written straight into qpos; the model is never integrated.
    hull = spec.worldbody.add_body(name="hull", pos=[0.0, 0.0, 1.0])
    hull.add_freejoint(name="hull_pose")
    hull.add_geom(
        name="hull",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[cfg.hull_radius_m, cfg.hull_half_height_m, 0.0],
        contype=1,
        conaffinity=0,
        group=HULL_GROUP,
        rgba=[1.0, 0.2, 0.2, 1.0],
        mass=0.42,  # AR.Drone 2.0 with indoor hull; unused (nothing is integrated)
    )
    spec.worldbody.add_camera(name="eye", pos=[0.0, 0.0, 1.0], fovy=45.0)


def _add_lighting(spec, room: Room, cfg: SceneConfig) -> None:
    """Headlight = ambient only (no view-dependent shading). Diffuse light comes from
    ``cfg.n_lights`` directional lights at ``cfg.light_elevation_deg``, evenly spread in
    azimuth, scaled so the floor receives exactly ``room.lighting.directional``. Directional
    light shades each flat face uniformly, so the per-vertex (Gouraud) lighting of the classic
    renderer draws no false edges across large triangles (a point light would)."""
    a = room.lighting.ambient
    hl = spec.visual.headlight
    hl.active, hl.ambient, hl.diffuse, hl.specular = 1, [a] * 3, [0.0] * 3, [0.0] * 3
    elev = math.radians(cfg.light_elevation_deg)
    each = room.lighting.directional / (cfg.n_lights * math.sin(elev))
    for k in range(cfg.n_lights):
        az = math.radians(cfg.light_azimuth0_deg) + 2 * math.pi * k / cfg.n_lights
        direction = [
            -math.cos(elev) * math.cos(az),
            -math.cos(elev) * math.sin(az),
            -math.sin(elev),
        ]
        spec.worldbody.add_light(
            name=f"light_{k}",
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            pos=[0.0, 0.0, room.ceiling],
            dir=direction,
            diffuse=[each] * 3,
            ambient=[0.0] * 3,
            specular=[0.0] * 3,
            castshadow=False,
        )


def build_spec(room: Room, texels_per_m: float, cfg: SceneConfig):
    """The complete ``mujoco.MjSpec`` of ``room`` (see the module docstring)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"monoexplore_{room.name}"
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 0
    for surf in room_surfaces(room):
        _add_visual(spec, room, surf, texels_per_m, cfg)
    _add_collision(spec, room, cfg)
    _add_hull_and_camera(spec, cfg)
    _add_lighting(spec, room, cfg)
    return spec


class RoomScene:
    """A room compiled to MuJoCo, with the simulator's geometry queries.

    Not thread-safe: queries share one ``MjData``; give each thread its own scene (renderers
    keep their own ``MjData``).
    """

    def __init__(
        self, room: Room, texels_per_m: float = 160.0, config: SceneConfig | None = None
    ) -> None:
        if not (math.isfinite(texels_per_m) and texels_per_m > 0):
            raise MonoexploreError(f"texels_per_m must be a positive number, got {texels_per_m}")
        self.room = room
        self.texels_per_m = float(texels_per_m)
        self.config = config or SceneConfig()
        self.surfaces = room_surfaces(room)
        try:
            self.model = build_spec(room, self.texels_per_m, self.config).compile()
        except ValueError as exc:  # MuJoCo compile errors
            raise MonoexploreError(f"room '{room.name}': MuJoCo could not build it: {exc}") from exc
        self._set_clipping()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self._init_lookup()

    def _set_clipping(self) -> None:
        xmin, ymin, xmax, ymax = self.room.bounds()
        extent = math.hypot(math.hypot(xmax - xmin, ymax - ymin), self.room.ceiling)
        self.model.stat.extent = extent
        self.model.vis.map.znear = self.config.znear_m / extent
        self.model.vis.map.zfar = 2.5

    def _init_lookup(self) -> None:
        m = self.model
        name = lambda i: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) or ""  # noqa: E731
        self.hull_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hull")
        self.hull_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hull")
        self.camera_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "eye")
        kinds, textures = [], []
        for i in range(m.ngeom):
            n = name(i)
            kind = n.removeprefix("col_").split("_")[0] if n.startswith("col_") else ""
            kinds.append(kind)
            textures.append(self._solid_texture(n))
        self._geom_kind = kinds
        self._geom_texture = textures
        self._prisms = room_prisms(self.room)
        self._ray_groups = np.zeros(6, dtype=np.uint8)
        self._ray_groups[COLLISION_GROUP] = 1
        self._ray_geom = np.zeros(1, dtype=np.int32)
        self._down = np.array([0.0, 0.0, -1.0])

    def _solid_texture(self, geom_name: str) -> Texture | None:
        if geom_name == "col_floor":
            return self.room.floor_texture
        if geom_name.startswith("col_obstacle_"):
            return self.room.obstacles[int(geom_name.rsplit("_", 1)[1])].texture
        return None

    # --- SceneQueries ---------------------------------------------------------------------

    def hull_contacts(self, position: np.ndarray, yaw: float) -> list[Contact]:
        """Penetrating contacts of the hull at ``position`` (world, m) with yaw ``yaw``: one per
        touched solid (MuJoCo may report several points per pair; the deepest is kept), normal
        from the surface to the drone."""
        m, d = self.model, self.data
        if not math.isfinite(yaw):
            raise MonoexploreError(f"yaw must be a finite number, got {yaw!r}")
        d.qpos[0:3] = _finite_point(position, "position")
        d.qpos[3:7] = quat_from_yaw(float(yaw))
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if d.ncon == 0:
            return []
        con = d.contact
        dists, geoms, frames = con.dist, con.geom, con.frame
        deepest: dict[int, tuple[float, np.ndarray]] = {}
        for k in np.flatnonzero(dists < 0.0):
            g1, g2 = int(geoms[k, 0]), int(geoms[k, 1])
            other, sign = (g2, -1.0) if g1 == self.hull_geom else (g1, 1.0)
            pen = -float(dists[k])
            if other not in deepest or pen > deepest[other][0]:
                deepest[other] = (pen, sign * frames[k, :3].astype(float))
        return [Contact(n, pen, self._geom_kind[g]) for g, (pen, n) in deepest.items()]

    def _ray_down(self, position: np.ndarray) -> tuple[float, int]:
        pnt = _finite_point(position, "position")
        dist = mujoco.mj_ray(
            self.model,
            self.data,
            pnt,
            self._down,
            self._ray_groups,
            1,
            self.hull_body,
            self._ray_geom,
        )
        return float(dist), int(self._ray_geom[0])

    def range_down(self, position: np.ndarray, max_range_m: float = 6.0) -> float:
        """Distance straight down to the floor or an obstacle top; NaN beyond ``max_range_m``."""
        dist, _ = self._ray_down(position)
        return dist if 0.0 <= dist <= max_range_m else math.nan

    def texture_below(self, position: np.ndarray) -> Texture:
        """Texture of the floor or obstacle top straight below (floor's if nothing is hit)."""
        dist, geom = self._ray_down(position)
        tex = self._geom_texture[geom] if dist >= 0.0 and geom >= 0 else None
        return tex if tex is not None else self.room.floor_texture

    def clearance(self, position: np.ndarray) -> float:
        """Exact 3-D distance to the nearest wall face or obstacle solid (0 inside one)."""
        p = _finite_point(position, "position")
        return float(nearest_surface_distance(self._prisms, p)[0])


def _finite_point(position: np.ndarray, what: str) -> np.ndarray:
    try:
        p = np.asarray(position, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        p = np.zeros(0)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise MonoexploreError(f"{what} must be 3 finite numbers (x, y, z), got {position!r}")
    return p
