"""Room files (DESIGN.md §2, schema version 1): strict YAML loading and validation.

``load_room("airlab")`` loads a built-in room; ``load_room("my/room.yaml")`` a file. Every
problem raises :class:`RoomError` whose ``field`` is the dotted path of the offending value
(``outline[3]``, ``walls[0].texture``, ``obstacles[2].size``, ``start.position``, ...); file-level
problems use ``file`` and a document that is not a mapping uses ``<root>``. Nothing is
half-built: the result is a fully validated frozen :class:`Room` or an exception.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from monoexplore.errors import RoomError
from monoexplore.world import geometry as geo
from monoexplore.world.room import (
    BoxObstacle,
    CylinderObstacle,
    Lighting,
    Obstacle,
    Room,
    StartPose,
    Texture,
    WallOverride,
)

SCHEMA_VERSION = 1
HULL_RADIUS_M = 0.26  # DESIGN §6: the start must leave the hull this much room
CEILING_RANGE_M = (0.5, 10.0)  # open below, closed above
MAX_COORDINATE_M = 1e4  # a room, not a map of the world: keeps the geometry well-conditioned
_TOL = 1e-9
_TOP_KEYS = ("version", "name", "ceiling", "outline", "wall_texture", "walls", "floor_texture",
             "ceiling_texture", "obstacles", "start", "lighting")  # fmt: skip
_REQUIRED = ("version", "name", "outline", "start")
_DEFAULTS: dict[str, Any] = {
    "ceiling": 2.7,
    "wall_texture": "plain",
    "floor_texture": "carpet",
    "ceiling_texture": "plain",
    "walls": [],
    "obstacles": [],
    "lighting": {},
}
_OBSTACLE_KEYS = {
    "box": (("type", "center", "size", "height"), ("yaw", "texture")),
    "cylinder": (("type", "center", "radius", "height"), ("texture",)),
}


# --- public API ---------------------------------------------------------------------------------


def builtin_rooms() -> list[str]:
    """Names of the rooms that ship with the package (``world/builtin/*.yaml``)."""
    folder = resources.files("monoexplore.world").joinpath("builtin")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_room(spec: str | os.PathLike[str]) -> Room:
    """A built-in room by name, a generated one, or the room in the YAML file at ``spec``.

    ``gen:N`` is the generated room of seed N (:func:`monoexplore.world.generator.generate_room`).
    A name wins over a file of the same name in the working directory (use ``./name``)."""
    if isinstance(spec, str) and spec.startswith("gen:"):
        from monoexplore.world.generator import generate_room  # lazy: it imports this module
        from monoexplore.world.roomspec import parse_gen_spec

        return generate_room(parse_gen_spec(spec))
    if isinstance(spec, str) and spec in builtin_rooms():
        text = resources.files("monoexplore.world").joinpath(f"builtin/{spec}.yaml").read_text()
        return room_from_yaml(text, source=f"builtin:{spec}")
    if not isinstance(spec, (str, os.PathLike)):
        raise RoomError("file", f"expected a room name or a path, got {type(spec).__name__}")
    path = Path(spec)
    if not path.is_file():
        names = ", ".join(builtin_rooms())
        raise RoomError(
            "file", f"no such file, and not a built-in room ({names}) or gen:N", str(spec)
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RoomError("file", f"cannot read: {exc}", str(spec)) from exc
    return room_from_yaml(text, source=str(spec))


def room_from_yaml(text: str, source: str = "<yaml>") -> Room:
    """Parse YAML text (duplicate keys rejected) and validate it as a room."""
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise RoomError("file", f"YAML error{where}: {exc.problem}", source) from exc
    except yaml.YAMLError as exc:
        raise RoomError("file", f"YAML error: {exc}", source) from exc
    return room_from_dict(data, source)


def room_from_dict(data: object, source: str = "<dict>") -> Room:
    """Validate plain data (as parsed from YAML) and build the frozen :class:`Room`."""
    return _Validator(source).room(data)


def room_to_dict(room: Room) -> dict[str, Any]:
    """Plain-data form of ``room`` that :func:`room_from_dict` turns back into an equal Room."""
    return {
        "version": room.version,
        "name": room.name,
        "ceiling": room.ceiling,
        "outline": [list(p) for p in room.outline],
        "wall_texture": room.wall_texture.value,
        "walls": [{"edge": w.edge, "texture": w.texture.value} for w in room.walls],
        "floor_texture": room.floor_texture.value,
        "ceiling_texture": room.ceiling_texture.value,
        "obstacles": [obstacle_to_dict(o) for o in room.obstacles],
        "start": {"position": list(room.start.position), "yaw": room.start.yaw},
        "lighting": {"ambient": room.lighting.ambient, "directional": room.lighting.directional},
    }


def obstacle_to_dict(o: Obstacle) -> dict[str, Any]:
    """Plain-data form of one obstacle, as in a room file."""
    if isinstance(o, CylinderObstacle):
        return {"type": "cylinder", "center": list(o.center), "radius": o.radius,
                "height": o.height, "texture": o.texture.value}  # fmt: skip
    return {"type": "box", "center": list(o.center), "size": list(o.size), "height": o.height,
            "yaw": o.yaw, "texture": o.texture.value}  # fmt: skip


# --- YAML ---------------------------------------------------------------------------------------


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys instead of keeping the last one."""


def _construct_unique_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    seen: set[object] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, (str, int, float, bool)):
            continue  # unhashable or odd keys are reported by the validator
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping
)


# --- validation ---------------------------------------------------------------------------------


class _Validator:
    """Checks one room document; every method raises RoomError(field, message, source)."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, message: str) -> RoomError:
        return RoomError(field, message, self.source)

    # --- scalars ---

    def mapping(self, value: object, field: str, allowed, required=()) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(field, f"expected a mapping, got {_kind(value)}")
        prefix = f"{field}." if field != "<root>" else ""
        for key in value:
            if key not in allowed:
                hint = ", ".join(allowed)
                raise self.fail(f"{prefix}{key}", f"unknown key (allowed: {hint})")
        for key in required:
            if key not in value:
                raise self.fail(f"{prefix}{key}", "required key is missing")
        return value

    def number(self, value: object, field: str) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(field, f"expected a number, got {_kind(value)}")
        if not math.isfinite(float(value)):
            raise self.fail(field, f"must be finite, got {value!r}")
        return float(value)

    def positive(self, value: object, field: str) -> float:
        x = self.number(value, field)
        if x <= 0:
            raise self.fail(field, f"must be positive, got {x:g}")
        return x

    def integer(self, value: object, field: str) -> int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise self.fail(field, f"expected an integer, got {_kind(value)}")
        return int(value)

    def texture(self, value: object, field: str) -> Texture:
        try:
            return Texture(value)
        except (ValueError, TypeError):
            known = ", ".join(t.value for t in Texture)
            raise self.fail(field, f"unknown texture {value!r} (known: {known})") from None

    def pair(self, value: object, field: str) -> tuple[float, float]:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.fail(field, f"expected [x, y] (two numbers), got {value!r}")
        x, y = self.number(value[0], field), self.number(value[1], field)
        if max(abs(x), abs(y)) > MAX_COORDINATE_M:
            raise self.fail(field, f"coordinates must be within +-{MAX_COORDINATE_M:g} m")
        return x, y

    def items(self, value: object, field: str) -> list[Any]:
        if not isinstance(value, (list, tuple)):
            raise self.fail(field, f"expected a list, got {_kind(value)}")
        return list(value)

    # --- document ---

    def room(self, data: object) -> Room:
        doc = dict(_DEFAULTS) | dict(self.mapping(data, "<root>", _TOP_KEYS, _REQUIRED))
        version = self.integer(doc["version"], "version")
        if version != SCHEMA_VERSION:
            raise self.fail("version", f"unsupported schema version {version} (expected 1)")
        name = doc["name"]
        if not isinstance(name, str) or not name.strip():
            raise self.fail("name", f"expected a non-empty string, got {name!r}")
        ceiling = self.ceiling(doc["ceiling"])
        outline = self.outline(doc["outline"])
        textures = {
            k: self.texture(doc[k], k) for k in ("wall_texture", "floor_texture", "ceiling_texture")
        }
        walls = self.walls(doc["walls"], len(outline))
        obstacles = tuple(
            self.obstacle(o, f"obstacles[{i}]", outline, ceiling)
            for i, o in enumerate(self.items(doc["obstacles"], "obstacles"))
        )
        start = self.start(doc["start"], outline, obstacles)
        lighting = self.lighting(doc["lighting"])
        return Room(
            name=name,
            ceiling=ceiling,
            outline=outline,
            start=start,
            walls=walls,
            obstacles=obstacles,
            lighting=lighting,
            version=version,
            **textures,
        )

    def ceiling(self, value: object) -> float:
        c = self.number(value, "ceiling")
        lo, hi = CEILING_RANGE_M
        if not lo < c <= hi:
            raise self.fail("ceiling", f"must be in ({lo:g}, {hi:g}] m, got {c:g}")
        return c

    def outline(self, value: object) -> tuple[tuple[float, float], ...]:
        pts = self.items(value, "outline")
        if len(pts) < 3:
            raise self.fail("outline", f"needs at least 3 points, got {len(pts)}")
        outline = tuple(self.pair(p, f"outline[{i}]") for i, p in enumerate(pts))
        for i, p in enumerate(outline):
            j = (i + 1) % len(outline)
            if p == outline[j]:
                what = (
                    "the first point (the outline closes implicitly)" if j == 0 else f"outline[{i}]"
                )
                raise self.fail(f"outline[{j if j else i}]", f"repeats {what}")
        crossing = geo.self_intersection(outline)
        if crossing is not None:
            raise self.fail(
                "outline", f"self-intersecting: edges {crossing[0]} and {crossing[1]} meet"
            )
        area = geo.signed_area(outline)
        if abs(area) < 1e-6:
            raise self.fail("outline", "encloses zero area")
        if area < 0:
            raise self.fail(
                "outline",
                f"points are clockwise (area {area:.3g} m^2); list them counter-clockwise",
            )
        return outline

    def walls(self, value: object, n_edges: int) -> tuple[WallOverride, ...]:
        walls, seen = [], {}
        for i, w in enumerate(self.items(value, "walls")):
            field = f"walls[{i}]"
            w = self.mapping(w, field, ("edge", "texture"), ("edge", "texture"))
            edge = self.integer(w["edge"], f"{field}.edge")
            if not 0 <= edge < n_edges:
                raise self.fail(f"{field}.edge", f"edge {edge} out of range 0..{n_edges - 1}")
            if edge in seen:
                raise self.fail(f"{field}.edge", f"edge {edge} already set by walls[{seen[edge]}]")
            seen[edge] = i
            walls.append(WallOverride(edge, self.texture(w["texture"], f"{field}.texture")))
        return tuple(walls)

    def obstacle(self, value: object, field: str, outline, ceiling: float) -> Obstacle:
        kind = value.get("type") if isinstance(value, Mapping) else None
        if isinstance(value, Mapping) and "type" not in value:
            raise self.fail(f"{field}.type", "required key is missing ('box' or 'cylinder')")
        if isinstance(value, Mapping) and (not isinstance(kind, str) or kind not in _OBSTACLE_KEYS):
            raise self.fail(f"{field}.type", f"expected 'box' or 'cylinder', got {kind!r}")
        required, optional = _OBSTACLE_KEYS.get(kind, (("type",), ()))
        o = self.mapping(value, field, required + optional, required)
        center = self.pair(o["center"], f"{field}.center")
        if not geo.point_in_polygon(center, outline)[0]:
            raise self.fail(f"{field}.center", f"{list(center)} is outside the outline")
        height = self.positive(o["height"], f"{field}.height")
        if height > ceiling + _TOL:
            raise self.fail(f"{field}.height", f"{height:g} m is above the ceiling ({ceiling:g} m)")
        texture = self.texture(o.get("texture", "plain"), f"{field}.texture")
        if kind == "cylinder":
            radius = self.positive(o["radius"], f"{field}.radius")
            obstacle: Obstacle = CylinderObstacle(center, radius, height, texture)
            size_field = f"{field}.radius"
        else:
            size = self.pair(o["size"], f"{field}.size")
            if min(size) <= 0:
                raise self.fail(f"{field}.size", f"both extents must be positive, got {list(size)}")
            yaw = self.number(o.get("yaw", 0.0), f"{field}.yaw")
            obstacle = BoxObstacle(center, size, height, yaw, texture)
            size_field = f"{field}.size"
        if not geo.footprint_inside(obstacle, outline):
            raise self.fail(size_field, "the footprint reaches outside the outline")
        return obstacle

    def start(self, value: object, outline, obstacles) -> StartPose:
        s = self.mapping(value, "start", ("position", "yaw"), ("position",))
        pos = self.pair(s["position"], "start.position")
        yaw = self.number(s.get("yaw", 0.0), "start.yaw")
        if not geo.point_in_polygon(pos, outline)[0]:
            raise self.fail("start.position", f"{list(pos)} is outside the outline")
        a, b = geo.polygon_edges(outline)
        wall_d = geo.distance_to_segments(pos, a, b)[0]
        for j, o in enumerate(obstacles):
            d = float(geo.footprint_distance(o, pos)[0])
            if d <= _TOL:
                raise self.fail("start.position", f"{list(pos)} is inside obstacles[{j}]")
            if d < HULL_RADIUS_M:
                raise self.fail(
                    "start.position",
                    f"only {d:.3f} m from obstacles[{j}]; the hull needs {HULL_RADIUS_M} m",
                )
        k = int(np.argmin(wall_d))
        if wall_d[k] < HULL_RADIUS_M:
            raise self.fail(
                "start.position",
                f"only {wall_d[k]:.3f} m from wall edge {k}; the hull needs {HULL_RADIUS_M} m",
            )
        return StartPose(pos, yaw)

    def lighting(self, value: object) -> Lighting:
        light = self.mapping(value, "lighting", ("ambient", "directional"))
        levels = {}
        for key in ("ambient", "directional"):
            x = self.number(light.get(key, getattr(Lighting, key)), f"lighting.{key}")
            if not 0.0 <= x <= 1.0:
                raise self.fail(f"lighting.{key}", f"must be in [0, 1], got {x:g}")
            levels[key] = x
        return Lighting(**levels)


def _kind(value: object) -> str:
    return "nothing" if value is None else f"{type(value).__name__} {value!r}"[:80]
