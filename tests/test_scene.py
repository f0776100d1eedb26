"""RoomScene: MuJoCo model structure and the simulator's geometry queries (exact answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from monoexplore.errors import MonoexploreError
from monoexplore.sim.clearance import nearest_surface_distance, room_prisms
from monoexplore.sim.meshes import room_surfaces, triangulate_polygon
from monoexplore.sim.mujoco_gl import mujoco
from monoexplore.sim.scene import RoomScene, SceneConfig, texcoords
from monoexplore.world import load_room
from monoexplore.world.geometry import distance_to_surfaces, signed_area
from monoexplore.world.room import (
    BoxObstacle,
    CylinderObstacle,
    Room,
    StartPose,
    Texture,
    WallOverride,
)

HULL_R = SceneConfig().hull_radius_m
HULL_H = SceneConfig().hull_half_height_m
DESK = BoxObstacle((1.5, 3.8), (1.2, 0.6), 0.75, 0.0, Texture.WOOD)
CABINET = BoxObstacle((4.8, 1.2), (1.0, 0.5), 1.9, math.radians(30), Texture.BOOKSHELF)
PILLAR = CylinderObstacle((3.5, 3.0), 0.3, 2.7, Texture.CONCRETE)


def small_room() -> Room:
    """6 x 5 m room, one slanted wall (edge 1), a desk, a rotated cabinet and a pillar."""
    return Room(
        name="test_small",
        ceiling=2.7,
        outline=((0.0, 0.0), (6.0, 0.0), (6.5, 5.0), (0.0, 5.0)),
        wall_texture=Texture.PLAIN,
        floor_texture=Texture.CARPET,
        ceiling_texture=Texture.PLAIN,
        start=StartPose((1.0, 1.0), 0.0),
        walls=(WallOverride(0, Texture.POSTER), WallOverride(2, Texture.BRICK)),
        obstacles=(DESK, CABINET, PILLAR),
    )


@pytest.fixture(scope="module")
def scene() -> RoomScene:
    return RoomScene(small_room(), texels_per_m=40.0)


# --- model structure -------------------------------------------------------------------------


def test_every_surface_has_its_own_texture_at_physical_scale(scene: RoomScene) -> None:
    m = scene.model
    surfaces = room_surfaces(scene.room)
    # 4 walls + floor + ceiling + (4 sides + top) x 2 boxes + (side + top) for the cylinder
    assert len(surfaces) == 4 + 2 + 10 + 2
    assert m.ntex == m.nmat == m.nmesh == len(surfaces)
    pad = scene.config.texture_pad_texels
    for k, surf in enumerate(surfaces):
        tex_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, f"tex_{surf.surface_id}")
        assert tex_id == k
        tpm = 16.0 if surf.texture is Texture.PLAIN else 40.0
        assert m.tex_width[k] == max(1, round(surf.width_m * tpm)) + 2 * pad
        assert m.tex_height[k] == max(1, round(surf.height_m * tpm)) + 2 * pad


def test_visual_geoms_do_not_collide_and_solids_are_hidden(scene: RoomScene) -> None:
    m = scene.model
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
        if name.startswith("vis_"):
            assert (m.geom_contype[g], m.geom_conaffinity[g], m.geom_group[g]) == (0, 0, 0)
        elif name.startswith("col_"):
            assert (m.geom_contype[g], m.geom_conaffinity[g], m.geom_group[g]) == (0, 1, 3)
        else:
            assert name == "hull"
            assert (m.geom_contype[g], m.geom_group[g]) == (1, 4)
            assert m.geom_size[g][:2] == pytest.approx([HULL_R, HULL_H])


def test_texcoords_map_top_left_of_surface_to_top_left_of_texture() -> None:
    wall = room_surfaces(small_room())[0]  # vertices: top-left, top-right, bottom-right, ...
    uv = texcoords(wall, tex_w=120, tex_h=70, pad=10)
    assert uv[0] == pytest.approx([10 / 120, 10 / 70])
    assert uv[1] == pytest.approx([110 / 120, 10 / 70])
    assert uv[2] == pytest.approx([110 / 120, 60 / 70])


def test_wall_meshes_face_into_the_room_and_obstacles_face_out() -> None:
    room = small_room()
    centre = np.array([3.0, 2.5, 1.35])
    for surf in room_surfaces(room):
        v = surf.vertices[surf.faces]
        winding_n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])  # CCW seen from the front
        assert np.all(np.sum(winding_n * surf.normals[surf.faces[:, 0]], axis=1) > 0)
        to_centre = centre - surf.vertices.mean(axis=0)
        facing = float(np.dot(surf.normals.mean(axis=0), to_centre))
        if surf.kind in ("wall", "floor", "ceiling"):
            assert facing > 0, surf.surface_id


@pytest.mark.parametrize(
    "poly",
    [
        [(0, 0), (9, 0), (9, 6), (6.5, 6), (6.5, 7.5), (0, 7.5)],  # airlab-like, concave
        [(0, 0), (4, 0), (4, 4), (2, 1.5), (0, 4)],  # deep notch
        [(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (3, 3), (3, 4), (0, 4)],  # C shape
    ],
)
def test_triangulation_covers_the_polygon_exactly(poly) -> None:
    pts = np.asarray(poly, dtype=float)
    tris = triangulate_polygon(pts)
    assert len(tris) == len(pts) - 2
    a, b, c = pts[tris[:, 0]], pts[tris[:, 1]], pts[tris[:, 2]]
    areas = 0.5 * (
        (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    )
    assert np.all(areas > 0)  # all counter-clockwise
    assert areas.sum() == pytest.approx(signed_area(pts), abs=1e-12)


# --- hull contacts ---------------------------------------------------------------------------


def test_hull_contact_with_wall_at_0p2_but_not_at_0p4(scene: RoomScene) -> None:
    hit = scene.hull_contacts(np.array([3.0, 0.2, 1.2]), 0.3)
    assert len(hit) == 1
    assert hit[0].surface == "wall"
    assert hit[0].normal == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)
    assert hit[0].penetration_m == pytest.approx(HULL_R - 0.2, abs=1e-6)
    assert scene.hull_contacts(np.array([3.0, 0.4, 1.2]), 0.3) == []


def test_hull_contact_normal_of_a_slanted_wall(scene: RoomScene) -> None:
    # edge 1 runs (6, 0) -> (6.5, 5); its inward unit normal is (-5, 0.5)/|.|
    n_in = np.array([-5.0, 0.5]) / math.hypot(5.0, 0.5)
    on_wall = np.array([6.25, 2.5])
    hit = scene.hull_contacts(np.array([*(on_wall + 0.2 * n_in), 1.0]), 0.0)
    assert len(hit) == 1 and hit[0].surface == "wall"
    assert hit[0].normal[:2] == pytest.approx(n_in, abs=1e-6)
    assert hit[0].penetration_m == pytest.approx(0.06, abs=1e-6)


def test_hull_contacts_with_floor_ceiling_and_obstacles(scene: RoomScene) -> None:
    (floor,) = scene.hull_contacts(np.array([2.5, 2.0, HULL_H - 0.03]), 0.0)
    assert floor.surface == "floor" and floor.penetration_m == pytest.approx(0.03, abs=1e-6)
    assert floor.normal == pytest.approx([0, 0, 1], abs=1e-9)
    (ceil,) = scene.hull_contacts(np.array([2.5, 2.0, 2.7 - HULL_H + 0.02]), 0.0)
    assert ceil.surface == "ceiling" and ceil.normal == pytest.approx([0, 0, -1], abs=1e-9)
    # pillar: centre distance 0.5 < 0.3 + 0.26
    (pil,) = scene.hull_contacts(np.array([3.5 + 0.5, 3.0, 1.5]), 1.0)
    assert pil.surface == "obstacle" and pil.penetration_m == pytest.approx(0.06, abs=1e-4)
    assert pil.normal == pytest.approx([1, 0, 0], abs=3e-3)  # MuJoCo convex CCD, ~0.1 deg
    # desk side (x = 2.1 face), hull at desk height
    (desk,) = scene.hull_contacts(np.array([2.1 + 0.2, 3.8, 0.5]), 0.0)
    assert desk.surface == "obstacle" and desk.normal == pytest.approx([1, 0, 0], abs=1e-6)
    # above the desk top: clear at 0.1 m gap, touching below
    assert scene.hull_contacts(np.array([1.5, 3.8, 0.75 + HULL_H + 0.1]), 0.0) == []
    (top,) = scene.hull_contacts(np.array([1.5, 3.8, 0.75 + HULL_H - 0.01]), 0.0)
    assert top.normal == pytest.approx([0, 0, 1], abs=1e-6)
    assert top.penetration_m == pytest.approx(0.01, abs=1e-6)


def test_no_contacts_in_free_space(scene: RoomScene) -> None:
    assert scene.hull_contacts(np.array([2.5, 2.0, 1.5]), 2.0) == []


# --- ray down, texture below ----------------------------------------------------------------


def test_range_down_reads_desk_top_or_floor(scene: RoomScene) -> None:
    assert scene.range_down(np.array([1.5, 3.8, 1.6])) == pytest.approx(1.6 - 0.75, abs=1e-9)
    assert scene.range_down(np.array([2.5, 2.0, 1.6])) == pytest.approx(1.6, abs=1e-9)
    # rotated cabinet: its centre is over the top
    assert scene.range_down(np.array([4.8, 1.2, 2.5])) == pytest.approx(2.5 - 1.9, abs=1e-9)
    assert math.isnan(scene.range_down(np.array([2.5, 2.0, 1.6]), max_range_m=1.0))


def test_range_down_ignores_the_hull(scene: RoomScene) -> None:
    scene.hull_contacts(np.array([2.5, 2.0, 1.0]), 0.0)  # park the hull right below
    assert scene.range_down(np.array([2.5, 2.0, 1.6])) == pytest.approx(1.6, abs=1e-9)


def test_texture_below(scene: RoomScene) -> None:
    assert scene.texture_below(np.array([1.5, 3.8, 1.6])) is Texture.WOOD
    assert scene.texture_below(np.array([4.8, 1.2, 2.5])) is Texture.BOOKSHELF
    assert scene.texture_below(np.array([2.5, 2.0, 1.6])) is Texture.CARPET


# --- clearance -------------------------------------------------------------------------------


def test_clearance_analytic_cases(scene: RoomScene) -> None:
    assert scene.clearance(np.array([3.0, 0.3, 1.0])) == pytest.approx(0.3)  # south wall
    assert scene.clearance(np.array([3.5, 2.2, 1.0])) == pytest.approx(0.5)  # pillar
    # 0.2 above the desk top, well inside its footprint
    assert scene.clearance(np.array([1.5, 3.8, 0.95])) == pytest.approx(0.2)
    # beyond the desk corner (2.1, 3.5, 0.75) diagonally
    p = np.array([2.1 + 0.1, 3.5 - 0.2, 0.75 + 0.2])
    assert scene.clearance(p) == pytest.approx(math.sqrt(0.01 + 0.04 + 0.04))
    assert scene.clearance(np.array([1.5, 3.8, 0.5])) == 0.0  # inside the desk


@given(
    st.floats(-0.5, 7.0),
    st.floats(-0.5, 5.5),
    st.floats(-0.3, 3.0),
)
def test_clearance_matches_world_geometry(x: float, y: float, z: float) -> None:
    room = small_room()
    p = np.array([[x, y, z]])
    ours = nearest_surface_distance(room_prisms(room), p)
    assert ours == pytest.approx(distance_to_surfaces(room, p), abs=1e-9)


# --- bad input, speed, built-in room -------------------------------------------------------


@pytest.mark.parametrize("bad", [[1.0, 2.0], [1.0, math.nan, 1.0], "abc"])
def test_bad_positions_raise_clear_errors(scene: RoomScene, bad) -> None:
    with pytest.raises(MonoexploreError, match="position"):
        scene.hull_contacts(bad, 0.0)
    with pytest.raises(MonoexploreError, match="position"):
        scene.range_down(np.array([1.0, math.inf, 1.0]))


def test_bad_texels_per_m() -> None:
    with pytest.raises(MonoexploreError, match="texels_per_m"):
        RoomScene(small_room(), texels_per_m=0.0)


def test_builtin_airlab_scene() -> None:
    room = load_room("airlab")
    scene = RoomScene(room, texels_per_m=20.0)
    x, y = room.start.position
    assert scene.range_down(np.array([x, y, 1.0])) == pytest.approx(1.0)
    assert scene.clearance(np.array([x, y, 1.0])) >= 1.0 - 1e-9
    assert scene.hull_contacts(np.array([x, y, 1.0]), room.start.yaw) == []
    assert scene.model.ntex == len(room_surfaces(room))
