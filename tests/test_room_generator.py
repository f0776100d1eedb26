"""Procedural rooms (world/generator.py): every one of 500 seeds gives a valid, flyable,
connected room (checked here independently of the generator's own raster), the same seed
gives the same bytes, the distribution covers what docs/world.md claims, ``gen:`` specs and
ranges parse, the CLI writes files that check-room accepts, and a generated room renders."""

from __future__ import annotations

import gc
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from monoexplore.cli import main
from monoexplore.errors import RoomError
from monoexplore.world import (
    HULL_RADIUS_M,
    BoxObstacle,
    CylinderObstacle,
    GeneratedRoom,
    Room,
    Texture,
    expand_room_specs,
    generate_room,
    generate_room_dict,
    generate_room_yaml,
    load_room,
    room_from_dict,
    room_from_yaml,
)
from monoexplore.world.floorplan import rasterize_room
from monoexplore.world.generator import TEST_SEEDS, TRAINING_SEEDS, generate
from monoexplore.world.geometry import (
    clearance_2d,
    distance_to_segments,
    footprint_distance,
    polygon_edges,
    signed_area,
)

SEEDS = range(500)
PASSAGE_M = HULL_RADIUS_M + 0.3  # the configuration space: clearance >= hull + margin
TOL_M = 0.1  # grid tolerance of the independent connectivity check (see _connected)
NEAR_FLIGHT = (0.9, 1.3)


@pytest.fixture(scope="module")
def corpus() -> list[GeneratedRoom]:
    return [generate(seed) for seed in SEEDS]


# --- independent checks --------------------------------------------------------------------


def _diameter(room: Room) -> float:
    p = np.asarray(room.outline)
    return float(np.max(np.linalg.norm(p[:, None] - p[None], axis=2)))


def _connected(room: Room, res: float = 0.05) -> bool:
    """On a 5 cm floor-plan raster with the exact clearance at each cell centre: every cell
    with clearance >= PASSAGE + TOL is 4-connected to the start through cells with clearance
    >= PASSAGE - TOL. This is what any grid can confirm about the generator's rule (one
    component at PASSAGE on its 10 cm grid): the clearance is 1-Lipschitz, so moving from its
    cell centres to ours costs at most 0.071 m (half its cell diagonal) and following its
    4-connected path at most 0.05 + 0.035 m; TOL covers both."""
    plan = rasterize_room(room, res, z_min_m=0.0, margin_m=0.0)  # z_min 0: every obstacle
    clear = np.zeros(plan.shape)
    clear[plan.inside] = clearance_2d(room, plan.cell_centers_world()[plan.inside])
    labels, _ = ndimage.label(clear >= PASSAGE_M - TOL_M)
    rows, cols = plan.world_to_cell(np.asarray(room.start.position))
    start = labels[rows[0], cols[0]]
    return bool(start > 0 and np.all(labels[clear >= PASSAGE_M + TOL_M] == start))


def _edge_gaps(o, room: Room) -> np.ndarray:
    """Distance from the footprint to each wall edge (footprints are convex and inside)."""
    a, b = polygon_edges(room.outline)
    if isinstance(o, CylinderObstacle):
        return distance_to_segments(o.center, a, b)[0] - o.radius
    corners = distance_to_segments(np.asarray(o.corners()), a, b).min(axis=0)
    ends = footprint_distance(o, a)
    return np.minimum(corners, np.minimum(ends, np.roll(ends, -1)))


def _boundary(o, step: float = 0.02) -> np.ndarray:
    if isinstance(o, CylinderObstacle):
        t = np.linspace(0, 2 * np.pi, max(int(2 * np.pi * o.radius / step), 8), endpoint=False)
        return np.asarray(o.center) + o.radius * np.stack([np.cos(t), np.sin(t)], axis=1)
    c = np.asarray(o.corners())
    pts = [np.linspace(c[k], c[(k + 1) % 4], 50, endpoint=False) for k in range(4)]
    return np.concatenate(pts)


def _plain_fraction(room: Room) -> float:
    a, b = polygon_edges(room.outline)
    lengths = np.linalg.norm(b - a, axis=1)
    plain = [room.edge_texture(i) is Texture.PLAIN for i in range(room.n_edges)]
    return float(lengths[plain].sum() / lengths.sum())


def _axis_aligned(room: Room) -> bool:
    a, b = polygon_edges(room.outline)
    return bool(np.all((a[:, 0] == b[:, 0]) | (a[:, 1] == b[:, 1])))


# --- validity over 500 seeds ---------------------------------------------------------------


def test_every_seed_loads_strictly_and_keeps_its_promises(corpus: list[GeneratedRoom]) -> None:
    bad = []
    for g in corpus:
        room = room_from_yaml(g.yaml_text, source=g.name)  # the strict loader
        checks = {
            "same room": room == g.room and room.name == f"gen-{g.seed}",
            "diameter": 4.0 <= _diameter(room) <= 16.0,
            "start clearance": clearance_2d(room, room.start.position)[0] >= 1.0,
            "yaw": -math.pi <= room.start.yaw < math.pi,
            "ceiling": 2.4 <= room.ceiling <= 3.5,
            "ccw": signed_area(room.outline) > 0,
            "obstacle heights": all(0 < o.height <= room.ceiling for o in room.obstacles),
        }
        bad += [f"{g.name}: {k}" for k, ok in checks.items() if not ok]
    assert not bad, bad


def test_every_seed_has_a_connected_configuration_space(corpus) -> None:
    bad = [g.name for g in corpus if not _connected(g.room)]
    assert not bad, bad


def test_obstacles_keep_off_walls_or_stand_against_them(corpus) -> None:
    bad = []
    for g in corpus:
        for j, o in enumerate(g.room.obstacles):
            gaps = _edge_gaps(o, g.room)
            against = gaps < 0.01  # "against a wall": 2 mm off it
            ok = np.all(gaps > 0) and np.all(against | (gaps >= 0.05)) and against.sum() <= 1
            if not ok:
                bad.append(f"{g.name} obstacles[{j}]: wall gaps {np.round(gaps, 3)}")
    assert not bad, bad[:10]


def test_obstacles_do_not_overlap(corpus) -> None:
    """Sampled footprint boundaries: no point of one footprint within 5 cm of another."""
    bad = []
    for g in corpus:
        obs = g.room.obstacles
        for i in range(len(obs)):
            pts = _boundary(obs[i])
            for j in range(i + 1, len(obs)):
                if footprint_distance(obs[j], pts).min() < 0.05 - 1e-9:
                    bad.append(f"{g.name}: obstacles {i} and {j}")
    assert not bad, bad[:10]


@settings(max_examples=20, deadline=None)
@given(st.integers(min_value=0, max_value=2**64))
def test_any_seed_gives_a_valid_connected_room(seed: int) -> None:
    g = generate(seed)
    assert room_from_yaml(g.yaml_text) == g.room
    assert 4.0 <= _diameter(g.room) <= 16.0
    assert clearance_2d(g.room, g.room.start.position)[0] >= 1.0
    assert _connected(g.room)


# --- determinism and the public functions ----------------------------------------------------


def test_same_seed_same_bytes_different_seeds_differ() -> None:
    assert generate_room_yaml(1001) == generate_room_yaml(1001)
    texts = {generate_room_yaml(s) for s in range(30)}
    assert len(texts) == 30


def test_same_bytes_in_another_process() -> None:
    """No dependence on hash randomisation or process state."""
    code = "from monoexplore.world import generate_room_yaml as g; print(g(1001), end='')"
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True).stdout  # fmt: skip
    assert out == generate_room_yaml(1001)


def test_dict_yaml_room_and_gen_spec_agree() -> None:
    room = generate_room(17)
    assert room.name == "gen-17"
    assert room_from_dict(generate_room_dict(17)) == room
    assert load_room("gen:17") == room
    assert room_from_yaml(generate_room_yaml(17)) == room


def test_seed_must_be_a_non_negative_integer() -> None:
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="non-negative integer"):
            generate(bad)  # type: ignore[arg-type]


def test_training_and_test_seeds_are_disjoint() -> None:
    assert list(TRAINING_SEEDS) == list(range(1, 51))
    assert list(TEST_SEEDS) == list(range(1001, 1021))


# --- the distribution ------------------------------------------------------------------------


def test_shapes_rotation_and_size_cover_the_range(corpus) -> None:
    shapes = Counter(g.shape for g in corpus)
    assert set(shapes) == {"rectangle", "L", "T", "U"}
    assert all(n >= 0.1 * len(corpus) for n in shapes.values()), shapes
    corners = {"rectangle": 4, "L": 6, "T": 8, "U": 8}
    assert all(g.room.n_edges == corners[g.shape] for g in corpus)
    rotated = [not _axis_aligned(g.room) for g in corpus]
    assert rotated == [g.rotated for g in corpus]
    assert 0.4 <= np.mean(rotated) <= 0.6
    across = np.array([_diameter(g.room) for g in corpus])
    assert across.min() < 4.3 and across.max() > 15.7
    assert np.histogram(across, bins=6, range=(4, 16))[0].min() >= 0.1 * len(corpus)
    assert np.allclose([g.across_m for g in corpus], across, atol=2e-3)


def test_ceiling_lighting_and_surface_textures(corpus) -> None:
    ceilings = np.array([g.room.ceiling for g in corpus])
    assert ceilings.min() < 2.5 and ceilings.max() > 3.4
    assert {g.room.floor_texture for g in corpus} == {Texture.CARPET, Texture.WOOD,
                                                      Texture.CONCRETE}  # fmt: skip
    assert {g.room.ceiling_texture for g in corpus} == {Texture.PLAIN, Texture.CONCRETE}
    walls = {g.room.edge_texture(i) for g in corpus for i in range(g.room.n_edges)}
    assert walls == set(Texture) - {Texture.CARPET}
    light = np.array([(g.room.lighting.ambient, g.room.lighting.directional) for g in corpus])
    assert np.all(light.min(axis=0) < 0.1) and np.all(light.max(axis=0) > 0.9)
    assert np.all((light.sum(axis=1) >= 0.4) & (light.sum(axis=1) <= 1.6))


def test_plain_wall_fraction_spans_0_to_70_percent(corpus) -> None:
    fractions = np.array([_plain_fraction(g.room) for g in corpus])
    assert fractions == pytest.approx([g.plain_fraction for g in corpus], abs=1e-9)
    assert fractions.min() < 0.03 and fractions.max() > 0.65 and fractions.max() <= 0.7
    assert np.histogram(fractions, bins=7, range=(0, 0.7))[0].min() >= 0.05 * len(corpus)


def test_obstacles_of_every_height_with_plain_low_and_near_flight_ones(corpus) -> None:
    boxes = [(o, g) for g in corpus for o in g.room.obstacles if isinstance(o, BoxObstacle)]
    cyls = [(o, g) for g in corpus for o in g.room.obstacles if isinstance(o, CylinderObstacle)]

    def band(lo: float, hi: float) -> list[BoxObstacle]:
        return [o for o, _ in boxes if lo <= o.height <= hi]

    low, near, tall = band(0.3, 0.7), band(*NEAR_FLIGHT), band(1.6, 2.2)
    assert len(band(0.7, 0.8)) >= 100  # desks and tables
    plain_share = {k: np.mean([o.texture is Texture.PLAIN for o in v])
                   for k, v in {"low": low, "near": near}.items()}  # fmt: skip
    assert plain_share["low"] >= 0.35 and plain_share["near"] >= 0.5, plain_share
    assert sum(o.texture is Texture.PLAIN for o in low) >= 100
    assert len(tall) >= 100
    against = [np.min(_edge_gaps(o, g.room)) < 0.01 for o, g in boxes if 1.6 <= o.height <= 2.2]
    assert np.mean(against) >= 0.5  # tall cabinets mostly stand against a wall
    pillars = [o for o, g in cyls if o.height == g.room.ceiling]
    stools = [o for o, _ in cyls if 0.4 <= o.height <= 0.8 and o.radius <= 0.25]
    assert len(pillars) >= 50 and len(stools) >= 100
    yaws = np.array([o.yaw for o, g in boxes if g.rotated])
    assert np.all(np.abs(yaws) <= math.pi / 4 + 1e-4) and np.ptp(yaws) > 1.4


def test_obstacle_density_scales_with_floor_area(corpus) -> None:
    counts = np.array([len(g.room.obstacles) for g in corpus])
    areas = np.array([signed_area(g.room.outline) for g in corpus])
    assert np.all(counts <= np.floor(areas / 6.0) + 1)  # at most 1 per 6 m^2, rounded up
    assert 0.03 <= np.mean(counts == 0) <= 0.25
    big = areas > np.median(areas)
    assert counts[big].mean() > 2 * counts[~big].mean()
    assert counts.max() >= 12


def test_takeoff_yaws_spread_over_the_circle(corpus) -> None:
    yaws = np.array([g.room.start.yaw for g in corpus])
    assert np.histogram(yaws, bins=8, range=(-math.pi, math.pi))[0].min() >= 0.08 * len(corpus)
    assert abs(np.mean(np.exp(1j * yaws))) < 0.15


# --- gen: specs -------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", ["gen:abc", "gen:-1", "gen:", "gen:1.5", "gen: 3", "gen:+3",
                                  "gen:1-3", "gen:٣"])  # fmt: skip
def test_malformed_gen_specs_are_file_errors(spec: str) -> None:
    with pytest.raises(RoomError, match="gen:N") as err:
        load_room(spec)
    assert err.value.field == "file" and err.value.source == spec


@pytest.mark.parametrize(
    ("specs", "expected"),
    [
        (["gen:1-3"], ["gen:1", "gen:2", "gen:3"]),
        (["gen:1-3,airlab"], ["gen:1", "gen:2", "gen:3", "airlab"]),
        (["airlab", "gen:7-7", "rooms/a.yaml"], ["airlab", "gen:7", "rooms/a.yaml"]),
        (["gen:1,4,9-10"], ["gen:1", "gen:4", "gen:9", "gen:10"]),
        (["gen:1", "4", "office", "5"], ["gen:1", "gen:4", "office", "5"]),
        ([" gen:2 , bare "], ["gen:2", "bare"]),
    ],
)
def test_room_spec_expansion(specs: list[str], expected: list[str]) -> None:
    assert expand_room_specs(specs) == expected


@pytest.mark.parametrize(
    ("specs", "match"),
    [
        (["gen:5-2"], "backwards"),
        (["gen:1-x"], "gen:A-B"),
        (["gen:"], "gen:A-B"),
        (["gen:-1"], "gen:A-B"),
        (["gen:0-10000"], "at most 10000"),
        (["gen:1-6000", "gen:6001-12000"], "more than 10000"),
        (["airlab,,office"], "empty"),
    ],
)
def test_bad_room_spec_lists(specs: list[str], match: str) -> None:
    with pytest.raises(RoomError, match=match) as err:
        expand_room_specs(specs)
    assert err.value.field == "file"


def test_the_largest_allowed_range_expands() -> None:
    rooms = expand_room_specs(["gen:1-10000"])
    assert len(rooms) == 10_000 and rooms[-1] == "gen:10000"


# --- CLI -------------------------------------------------------------------------------------


def test_cli_generate_writes_a_file_check_room_accepts(tmp_path: Path, capsys) -> None:
    out = tmp_path / "room.yaml"
    assert main(["rooms", "generate", "--seed", "3", "--out", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert "gen-3" in line and "plain walls" in line and "\n" not in line
    assert out.read_text() == generate_room_yaml(3)
    assert load_room(str(out)) == generate_room(3)
    assert main(["check-room", str(out)]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["check-room", "gen:3"]) == 0


def test_cli_generate_refuses_to_overwrite_without_force(tmp_path: Path, capsys) -> None:
    out = tmp_path / "room.yaml"
    out.write_text("keep me\n")
    assert main(["rooms", "generate", "--seed", "4", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert out.read_text() == "keep me\n"
    assert main(["rooms", "generate", "--seed", "4", "--out", str(out), "--force"]) == 0
    assert out.read_text() == generate_room_yaml(4)
    with pytest.raises(SystemExit):
        main(["rooms", "generate", "--seed", "-4", "--out", str(tmp_path / "x.yaml")])


def test_cli_rooms_and_rooms_list_list_the_builtins(capsys) -> None:
    assert main(["rooms"]) == 0
    bare = capsys.readouterr().out
    assert main(["rooms", "list"]) == 0
    assert capsys.readouterr().out == bare and "airlab" in bare and "office" in bare


# --- rendering ---------------------------------------------------------------------------------


def test_a_small_generated_room_builds_a_scene_and_renders() -> None:
    from monoexplore.geometry.camera import ardrone_front_camera
    from monoexplore.geometry.transforms import camera_pose_world
    from monoexplore.sim.render import MujocoRenderer
    from monoexplore.sim.scene import RoomScene

    rooms = [generate_room(s) for s in range(30)]
    room = min((r for r in rooms if r.obstacles), key=lambda r: signed_area(r.outline))
    scene = RoomScene(room, texels_per_m=20.0)
    x, y = room.start.position
    assert scene.hull_contacts(np.array([x, y, 1.0]), room.start.yaw) == []
    assert scene.clearance(np.array([x, y, 1.0])) >= 1.0 - 1e-9
    with MujocoRenderer(scene, ardrone_front_camera(), seed=0) as r:
        img = r.render(camera_pose_world(np.array([x, y, 1.0]), 0.0, 0.0, room.start.yaw))
    del r
    gc.collect()  # free the GL context now, not at interpreter shutdown
    assert img.shape == (360, 640, 3) and img.dtype == np.uint8
    assert img.std() > 2.0  # not a blank frame
