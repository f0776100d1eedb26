"""Room files: built-in rooms, loading by name or path, and one test per validation rule."""

from __future__ import annotations

import copy
import dataclasses
import math
from importlib import resources

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from monoexplore.errors import RoomError
from monoexplore.world import (
    HULL_RADIUS_M,
    BoxObstacle,
    CylinderObstacle,
    Room,
    Texture,
    builtin_rooms,
    load_room,
    room_from_dict,
    room_from_yaml,
    room_to_dict,
)
from monoexplore.world.floorplan import rasterize_room
from monoexplore.world.geometry import clearance_2d, signed_area

BUILTINS = ["airlab", "bare", "corridor", "office"]

BASE = {
    "version": 1,
    "name": "test",
    "ceiling": 2.7,
    "outline": [[0, 0], [6, 0], [6, 4], [0, 4]],
    "wall_texture": "plain",
    "walls": [{"edge": 0, "texture": "poster"}],
    "floor_texture": "carpet",
    "ceiling_texture": "plain",
    "obstacles": [
        {"type": "box", "center": [4, 2], "size": [1, 0.6], "height": 0.75, "yaw": 0.3,
         "texture": "wood"},
        {"type": "cylinder", "center": [1, 3], "radius": 0.3, "height": 2.7, "texture": "concrete"},
    ],
    "start": {"position": [2, 1.5], "yaw": 0.0},
    "lighting": {"ambient": 0.5, "directional": 0.5},
}  # fmt: skip


def test_builtin_names():
    assert builtin_rooms() == BUILTINS


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_room_loads_and_is_sane(name):
    room = load_room(name)
    assert isinstance(room, Room) and room.name == name
    assert 2.4 <= room.ceiling <= 3.0
    assert signed_area(room.outline) > 0
    assert clearance_2d(room, room.start.position)[0] >= 1.0  # start >= 1 m from everything


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_free_space_is_connected_and_flyable(name):
    """Free cells at least the hull radius from every wall/obstacle form one component that
    contains the start (5 cm grid; the hull needs 2 x 0.26 m gaps)."""
    room = load_room(name)
    plan = rasterize_room(room, 0.05)
    clearance = ndimage.distance_transform_edt(plan.free) * plan.resolution_m
    flyable = clearance >= HULL_RADIUS_M
    labels, n = ndimage.label(flyable)
    rows, cols = plan.world_to_cell(np.asarray(room.start.position))
    assert n == 1 and labels[rows[0], cols[0]] == 1


def test_builtin_file_has_a_comment_header():
    for name in BUILTINS:
        text = resources.files("monoexplore.world").joinpath(f"builtin/{name}.yaml").read_text()
        assert text.startswith("# ")


def test_airlab_matches_the_thesis_description():
    room = load_room("airlab")
    xs, ys = zip(*room.outline, strict=True)
    bbox_area = (max(xs) - min(xs)) * (max(ys) - min(ys))
    assert signed_area(room.outline) < bbox_area - 1.0  # irregular, not a rectangle
    pillars = [o for o in room.obstacles if isinstance(o, CylinderObstacle)]
    assert pillars and pillars[0].height == room.ceiling and pillars[0].texture is Texture.CONCRETE
    boxes = [o for o in room.obstacles if isinstance(o, BoxObstacle)]
    assert sum(o.height == 0.75 and o.texture is Texture.WOOD for o in boxes) >= 3  # desks
    assert sum(1.8 <= o.height <= 2.0 for o in boxes) >= 2  # cabinets
    textures = [room.edge_texture(i) for i in range(room.n_edges)]
    assert textures.count(Texture.POSTER) >= 2 and Texture.PLAIN in textures
    assert room.floor_texture is Texture.CARPET


def test_bare_has_at_most_one_textured_wall_and_no_furniture():
    room = load_room("bare")
    textured = [i for i in range(room.n_edges) if room.edge_texture(i).has_features]
    assert len(textured) <= 1 and room.obstacles == ()
    assert room.floor_texture is Texture.PLAIN


def test_corridor_is_a_dead_end():
    room = load_room("corridor")
    xs = [p[0] for p in room.outline]
    end = [i for i in range(room.n_edges) if room.edge(i)[0][0] == room.edge(i)[1][0] == max(xs)]
    assert len(end) == 1  # one closed wall at the far end
    (_, y0), (_, y1) = room.edge(end[0])
    assert abs(y1 - y0) == pytest.approx(2.4)
    assert all(room.edge_texture(i).has_features for i in range(room.n_edges))


def test_office_is_a_furnished_rectangle():
    room = load_room("office")
    assert len(room.outline) == 4 and signed_area(room.outline) == pytest.approx(7 * 5.5)
    assert Texture.BOOKSHELF in {o.texture for o in room.obstacles}
    textured = sum(room.edge_texture(i).has_features for i in range(4))
    assert textured >= 3


def test_path_works_like_a_name(tmp_path):
    text = resources.files("monoexplore.world").joinpath("builtin/office.yaml").read_text()
    path = tmp_path / "my_office.yaml"
    path.write_text(text)
    assert load_room(path) == load_room("office")
    assert load_room(str(path)) == load_room("office")


def test_defaults_for_optional_keys():
    room = room_from_dict({"version": 1, "name": "min", "outline": BASE["outline"],
                           "start": {"position": [2, 2]}})  # fmt: skip
    assert room.ceiling == 2.7 and room.start.yaw == 0.0
    assert room.wall_texture is Texture.PLAIN and room.floor_texture is Texture.CARPET
    assert room.ceiling_texture is Texture.PLAIN
    assert room.walls == () and room.obstacles == ()
    assert (room.lighting.ambient, room.lighting.directional) == (0.5, 0.5)


def test_obstacle_defaults_and_values():
    data = copy.deepcopy(BASE)
    del data["obstacles"][0]["yaw"], data["obstacles"][0]["texture"]
    room = room_from_dict(data)
    box = room.obstacles[0]
    assert isinstance(box, BoxObstacle) and box.yaw == 0.0 and box.texture is Texture.PLAIN
    assert box.size == (1.0, 0.6) and room.edge_texture(0) is Texture.POSTER
    assert room.edge_texture(1) is Texture.PLAIN


def test_obstacle_touching_a_wall_is_allowed():
    data = copy.deepcopy(BASE)
    data["obstacles"][0] = {"type": "box", "center": [5.75, 2], "size": [0.5, 1.0], "height": 2.0}
    assert room_from_dict(data).obstacles[0].center == (5.75, 2.0)


def test_round_trip_and_frozen():
    room = room_from_dict(BASE)
    assert room_from_dict(room_to_dict(room)) == room
    with pytest.raises(dataclasses.FrozenInstanceError):
        room.name = "other"  # type: ignore[misc]


def _set(path: str, value):
    """Mutation: set a dotted path (``obstacles.0.size``) in a deep copy of BASE."""

    def apply(d):
        keys = path.split(".")
        for k in keys[:-1]:
            d = d[int(k)] if isinstance(d, list) else d[k]
        last = keys[-1]
        if value is _DELETE:
            del d[int(last) if isinstance(d, list) else last]
        elif isinstance(d, list):
            d[int(last)] = value
        else:
            d[last] = value

    return apply


_DELETE = object()
SLIT = [[0, 0], [6, 0], [6, 4], [3.1, 4], [3.1, 1], [2.9, 1], [2.9, 4], [0, 4]]

# (case id, mutation of BASE, expected RoomError.field)
BAD = [
    ("unknown top-level key", _set("colour", "red"), "colour"),
    ("unknown start key", _set("start.pitch", 0.0), "start.pitch"),
    ("unknown obstacle key", _set("obstacles.0.radius", 1.0), "obstacles[0].radius"),
    ("unknown lighting key", _set("lighting.spot", 1.0), "lighting.spot"),
    ("unknown wall key", _set("walls.0.colour", "red"), "walls[0].colour"),
    ("missing outline", _set("outline", _DELETE), "outline"),
    ("missing start position", _set("start.position", _DELETE), "start.position"),
    ("version 2", _set("version", 2), "version"),
    ("version as string", _set("version", "1"), "version"),
    ("version as bool", _set("version", True), "version"),
    ("empty name", _set("name", "  "), "name"),
    ("name not a string", _set("name", 7), "name"),
    ("ceiling too low", _set("ceiling", 0.5), "ceiling"),
    ("ceiling too high", _set("ceiling", 10.01), "ceiling"),
    ("ceiling nan", _set("ceiling", float("nan")), "ceiling"),
    ("ceiling string", _set("ceiling", "high"), "ceiling"),
    ("outline not a list", _set("outline", "square"), "outline"),
    ("outline two points", _set("outline", [[0, 0], [1, 0]]), "outline"),
    ("outline point with one number", _set("outline.3", [1]), "outline[3]"),
    ("outline point not numeric", _set("outline.3", [0, "a"]), "outline[3]"),
    ("outline point infinite", _set("outline.2", [float("inf"), 4]), "outline[2]"),
    ("outline point too far", _set("outline.2", [1e300, 4]), "outline[2]"),
    ("outline repeated point", _set("outline", [[0, 0], [6, 0], [6, 0], [6, 4], [0, 4]]),
     "outline[2]"),
    ("outline repeats first point", _set("outline", [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]]),
     "outline[4]"),
    ("outline clockwise", _set("outline", [[0, 0], [0, 4], [6, 4], [6, 0]]), "outline"),
    ("outline self-intersecting", _set("outline", [[0, 0], [6, 4], [6, 0], [0, 4]]), "outline"),
    ("outline degenerate", _set("outline", [[0, 0], [3, 0], [6, 0]]), "outline"),
    ("wall_texture unknown", _set("wall_texture", "marble"), "wall_texture"),
    ("floor_texture unknown", _set("floor_texture", "grass"), "floor_texture"),
    ("ceiling_texture unknown", _set("ceiling_texture", 3), "ceiling_texture"),
    ("wall texture unknown", _set("walls.0.texture", "glass"), "walls[0].texture"),
    ("obstacle texture unknown", _set("obstacles.1.texture", "metal"), "obstacles[1].texture"),
    ("walls not a list", _set("walls", {"edge": 0}), "walls"),
    ("wall missing texture", _set("walls.0", {"edge": 0}), "walls[0].texture"),
    ("wall edge out of range", _set("walls.0.edge", 4), "walls[0].edge"),
    ("wall edge negative", _set("walls.0.edge", -1), "walls[0].edge"),
    ("wall edge not int", _set("walls.0.edge", 1.0), "walls[0].edge"),
    ("wall edge duplicate", _set("walls", [{"edge": 1, "texture": "brick"},
                                           {"edge": 1, "texture": "wood"}]), "walls[1].edge"),
    ("obstacles not a list", _set("obstacles", {"type": "box"}), "obstacles"),
    ("obstacle not a mapping", _set("obstacles.0", [1, 2]), "obstacles[0]"),
    ("obstacle type unknown", _set("obstacles.0.type", "sphere"), "obstacles[0].type"),
    ("obstacle type missing", _set("obstacles.0.type", _DELETE), "obstacles[0].type"),
    ("obstacle size missing", _set("obstacles.0.size", _DELETE), "obstacles[0].size"),
    ("obstacle center outside", _set("obstacles.0.center", [7, 2]), "obstacles[0].center"),
    ("obstacle center malformed", _set("obstacles.0.center", [1, 2, 3]), "obstacles[0].center"),
    ("box size negative", _set("obstacles.0.size", [1, -0.6]), "obstacles[0].size"),
    ("box size zero", _set("obstacles.0.size", [0, 0.6]), "obstacles[0].size"),
    ("cylinder radius negative", _set("obstacles.1.radius", -0.3), "obstacles[1].radius"),
    ("height zero", _set("obstacles.0.height", 0), "obstacles[0].height"),
    ("height above ceiling", _set("obstacles.0.height", 2.8), "obstacles[0].height"),
    ("box yaw nan", _set("obstacles.0.yaw", float("nan")), "obstacles[0].yaw"),
    ("box footprint outside", _set("obstacles.0.center", [5.7, 2]), "obstacles[0].size"),
    ("cylinder footprint outside", _set("obstacles.1.center", [0.2, 3]), "obstacles[1].radius"),
    ("start not a mapping", _set("start", [2, 1.5]), "start"),
    ("start outside", _set("start.position", [-1, 1]), "start.position"),
    ("start inside box", _set("start.position", [4, 2]), "start.position"),
    ("start inside cylinder", _set("start.position", [1.1, 3]), "start.position"),
    ("start too close to wall", _set("start.position", [2, 0.2]), "start.position"),
    ("start too close to obstacle", _set("start.position", [1.5, 3]), "start.position"),
    ("start yaw string", _set("start.yaw", "north"), "start.yaw"),
    ("start yaw infinite", _set("start.yaw", float("inf")), "start.yaw"),
    ("ambient above 1", _set("lighting.ambient", 1.5), "lighting.ambient"),
    ("directional negative", _set("lighting.directional", -0.1), "lighting.directional"),
    ("ambient string", _set("lighting.ambient", "bright"), "lighting.ambient"),
    ("lighting not a mapping", _set("lighting", 0.5), "lighting"),
]  # fmt: skip


@pytest.mark.parametrize(("mutate", "field"), [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_room_names_the_field(mutate, field):
    data = copy.deepcopy(BASE)
    mutate(data)
    with pytest.raises(RoomError) as info:
        room_from_dict(data, source="case.yaml")
    assert info.value.field == field
    assert info.value.source == "case.yaml"
    assert f"'{field}'" in str(info.value) and "case.yaml" in str(info.value)


def test_clockwise_message_says_so():
    data = copy.deepcopy(BASE) | {"outline": [[0, 0], [0, 4], [6, 4], [6, 0]]}
    with pytest.raises(RoomError, match="clockwise"):
        room_from_dict(data)


def test_box_straddling_a_slit_of_a_concave_outline():
    """All four corners are inside the outline, but the slit cuts through the box."""
    data = copy.deepcopy(BASE) | {"outline": SLIT, "walls": []}
    data["obstacles"] = [{"type": "box", "center": [3.4, 1.8], "size": [2, 1], "height": 1}]
    data["start"] = {"position": [1, 3]}
    with pytest.raises(RoomError) as info:
        room_from_dict(data)
    assert info.value.field == "obstacles[0].size"
    data["obstacles"][0]["center"] = [1.5, 1.8]
    assert room_from_dict(data).obstacles[0].center == (1.5, 1.8)


def test_not_a_mapping():
    for data in ([1, 2], None, "room", 3):
        with pytest.raises(RoomError) as info:
            room_from_dict(data)
        assert info.value.field == "<root>"


def test_ceiling_upper_bound_is_inclusive():
    data = copy.deepcopy(BASE) | {"ceiling": 10}
    assert room_from_dict(data).ceiling == 10.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("version: 1\noutline: [[0, 0], [1, 0]\n", "YAML error at line"),
        ("version: 1\nversion: 1\n", "duplicate key 'version'"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("", "expected a mapping, got nothing"),
    ],
)
def test_yaml_problems(text, match):
    with pytest.raises(RoomError, match=match) as info:
        room_from_yaml(text, source="x.yaml")
    assert info.value.field in ("file", "<root>")


def test_missing_file_and_unknown_name(tmp_path):
    for spec in (tmp_path / "nope.yaml", "no_such_room"):
        with pytest.raises(RoomError, match="not a built-in room") as info:
            load_room(spec)
        assert info.value.field == "file"
    with pytest.raises(RoomError) as info:
        load_room(42)  # type: ignore[arg-type]
    assert info.value.field == "file"


def test_yaml_file_with_an_error_reports_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("version: 1\nname: bad\noutline: [[0, 0], [1, 0], [1, 1]]\nstart: {}\n")
    with pytest.raises(RoomError) as info:
        load_room(path)
    assert info.value.field == "start.position" and info.value.source == str(path)


_JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
    st.lists(st.integers(-2, 8), max_size=3),
    st.dictionaries(st.sampled_from(["edge", "type", "x"]), st.integers(0, 3), max_size=2),
)


def _leaf_paths(d, prefix=()):
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        yield (*prefix, k)
        if isinstance(v, (dict, list)):
            yield from _leaf_paths(v, (*prefix, k))


_PATHS = list(_leaf_paths(BASE))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(_PATHS), _JUNK), min_size=1, max_size=3))
def test_fuzzed_rooms_never_crash(mutations):
    """Whatever junk replaces any values, the result is a valid Room or a RoomError."""
    data = copy.deepcopy(BASE)
    for path, junk in mutations:
        d = data
        try:
            for k in path[:-1]:
                d = d[k]
            d[path[-1]] = junk
        except (KeyError, IndexError, TypeError):
            continue
    try:
        room = room_from_dict(data)
    except RoomError as exc:
        assert exc.field
        return
    assert isinstance(room, Room) and math.isfinite(room.ceiling)
