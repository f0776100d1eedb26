"""Procedural rooms: ``generate_room(seed)`` draws a room from a distribution wide enough to
stand for real indoor spaces (docs/world.md, "Generated rooms"); ``load_room("gen:17")`` is
``generate_room(17)``.

The result goes through the strict loader: the generator builds the plain mapping, writes it
as YAML text and loads that text back with :func:`room_from_yaml`, so a generated room is
valid by the same rules as a hand-written file, and the file written by
``monoexplore rooms generate`` is exactly the room that ``gen:N`` gives.

**Seeding.** ``np.random.default_rng(seed).spawn(5)`` gives one independent child generator
per concern, in the fixed order of :data:`STREAMS`: ``outline`` (ceiling height, shape,
size, proportions, rotation), ``surfaces`` (plain-wall fraction, wall, floor and ceiling
textures), ``lighting``, ``start`` (take-off point and yaw) and ``obstacles`` (density and
count; then one child per obstacle). Changing how one concern is drawn leaves the others'
draws alone; a new concern is appended as a new stream. Same seed -> byte-identical YAML.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from monoexplore.errors import RoomError
from monoexplore.world import geometry as geo
from monoexplore.world.gen_config import ObstacleCategory, RoomGenConfig
from monoexplore.world.gen_furniture import YAW_DECIMALS, Layout, furnish
from monoexplore.world.gen_outline import Outline, OutlineSpec, diameter, sample_outline
from monoexplore.world.gen_space import FreeSpace
from monoexplore.world.loader import obstacle_to_dict, room_from_yaml
from monoexplore.world.room import Room

GENERATOR_VERSION = 1  # bump when the distribution changes (a seed then gives another room)
STREAMS = ("outline", "surfaces", "lighting", "start", "obstacles")
TRAINING_SEEDS = range(1, 51)  # tune on these
TEST_SEEDS = range(1001, 1021)  # report on these; never tune on them

__all__ = [
    "GENERATOR_VERSION",
    "STREAMS",
    "TEST_SEEDS",
    "TRAINING_SEEDS",
    "GeneratedRoom",
    "ObstacleCategory",
    "RoomGenConfig",
    "generate",
    "generate_room",
    "generate_room_dict",
    "generate_room_yaml",
    "write_generated_room",
]


@dataclass(frozen=True)
class GeneratedRoom:
    """A generated room with what was drawn to make it (for summaries and tests)."""

    seed: int
    room: Room
    yaml_text: str
    shape: str  # rectangle | L | T | U
    across_m: float  # outline diameter
    rotated: bool
    rotation_rad: float
    plain_fraction: float  # of the wall length
    categories: tuple[str, ...]  # per obstacle, in file order
    category_names: tuple[str, ...]  # every category of the distribution
    dropped: int  # obstacles drawn but never fitted

    @property
    def name(self) -> str:
        return self.room.name

    def summary(self) -> str:
        """One line: name, shape, size, plain-wall fraction, obstacle counts by category."""
        x0, y0, x1, y1 = self.room.bounds()
        turn = f", rotated {math.degrees(self.rotation_rad):.0f} deg" if self.rotated else ""
        counts = Counter(self.categories)
        per = ", ".join(f"{name} {counts[name]}" for name in self.category_names)
        return (
            f"{self.name}: {self.shape}, {self.across_m:.1f} m across ({x1 - x0:.1f} x "
            f"{y1 - y0:.1f} m, {geo.signed_area(self.room.outline):.0f} m^2{turn}), ceiling "
            f"{self.room.ceiling:.2f} m, plain walls {100 * self.plain_fraction:.0f} %, "
            f"{len(self.categories)} obstacle{'' if len(self.categories) == 1 else 's'} ({per})"
        )


def generate(seed: int, config: RoomGenConfig | None = None) -> GeneratedRoom:
    """The room of ``seed`` (a non-negative integer) under ``config`` (default distribution)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"generate: seed must be a non-negative integer, got {seed!r}")
    seed, cfg = int(seed), config or RoomGenConfig()
    rngs = dict(zip(STREAMS, np.random.default_rng(seed).spawn(len(STREAMS)), strict=True))
    ceiling = round(float(rngs["outline"].uniform(*cfg.ceiling_m)), 2)
    outline, space = _shell(rngs["outline"], cfg)
    start = _start(rngs["start"], space, cfg)
    surfaces, plain_fraction = _surfaces(rngs["surfaces"], outline.vertices, cfg)
    layout = Layout(np.asarray(outline.vertices), outline.rotation_rad % (0.5 * math.pi),
                    ceiling, np.asarray(start["position"]), space)  # fmt: skip
    furnish(rngs["obstacles"], layout, cfg)
    mapping = {
        "version": 1,
        "name": f"gen-{seed}",
        "ceiling": ceiling,
        "outline": [list(p) for p in outline.vertices],
        **surfaces,
        "obstacles": [obstacle_to_dict(o) for o in layout.obstacles],
        "start": start,
        "lighting": _lighting(rngs["lighting"], cfg),
    }
    text = _yaml_text(mapping, seed, outline, layout.categories)
    return GeneratedRoom(
        seed=seed,
        room=room_from_yaml(text, source=f"gen:{seed}"),
        yaml_text=text,
        shape=outline.shape,
        across_m=diameter(np.asarray(outline.vertices)),
        rotated=outline.rotated,
        rotation_rad=outline.rotation_rad,
        plain_fraction=plain_fraction,
        categories=tuple(layout.categories),
        category_names=tuple(c.name for c in cfg.categories),
        dropped=layout.dropped,
    )


def generate_room(seed: int, config: RoomGenConfig | None = None) -> Room:
    """The validated :class:`Room` named ``gen-<seed>``."""
    return generate(seed, config).room


def generate_room_yaml(seed: int, config: RoomGenConfig | None = None) -> str:
    """The room file's text (comment header + schema-v1 YAML); loads to ``generate_room``."""
    return generate(seed, config).yaml_text


def generate_room_dict(seed: int, config: RoomGenConfig | None = None) -> dict[str, Any]:
    """The room as plain data (as parsed from its YAML), for ``room_from_dict``."""
    return yaml.safe_load(generate(seed, config).yaml_text)


def write_generated_room(
    seed: int, path: str | os.PathLike[str], *, overwrite: bool = False,
    config: RoomGenConfig | None = None,
) -> GeneratedRoom:  # fmt: skip
    """Write the room file of ``seed`` to ``path``; an existing file is an error unless
    ``overwrite``."""
    gen = generate(seed, config)
    try:
        with open(path, "w" if overwrite else "x", encoding="utf-8") as f:
            f.write(gen.yaml_text)
    except FileExistsError:
        raise RoomError("file", "already exists; not overwriting it (--force to replace)",
                        str(path)) from None  # fmt: skip
    except OSError as exc:
        raise RoomError("file", f"cannot write: {exc}", str(path)) from exc
    return gen


# --- the shell: outline, start, surfaces, lighting ---------------------------------------------


def _shell(rng: np.random.Generator, cfg: RoomGenConfig) -> tuple[Outline, FreeSpace]:
    """Shape, size and rotation; the proportions are redrawn until the empty room has a
    take-off point and a connected configuration space (else a rectangle, always fine)."""
    names, probs = zip(*cfg.shape_probs, strict=True)
    shape = names[int(rng.choice(len(names), p=np.asarray(probs) / sum(probs)))]
    across = float(rng.uniform(cfg.across_m[0] + 0.005, cfg.across_m[1] - 0.005))
    rotated = bool(rng.random() < cfg.rotated_prob)
    spec = OutlineSpec(cfg.aspect, cfg.min_feature_m, cfg.min_room_width_m)
    for attempt in range(cfg.outline_attempts + 1):
        kind = shape if attempt < cfg.outline_attempts else "rectangle"
        outline = sample_outline(rng, kind, across, rotated, spec)
        space = FreeSpace(outline.vertices, cfg.grid_m, cfg.passage_radius_m)
        if len(_start_cells(space, cfg)) and space.connected():
            return outline, space
    raise ValueError(f"RoomGenConfig: no {across:.2f} m room with a take-off point and a "
                     "connected configuration space; widen min_room_width_m")  # fmt: skip


def _start_cells(space: FreeSpace, cfg: RoomGenConfig) -> np.ndarray:
    """Cell centres from which a point anywhere in the cell has the start clearance."""
    half_diagonal = cfg.grid_m / math.sqrt(2.0)
    return space.points_with_clearance(cfg.start_clearance_m + half_diagonal + 0.002)


def _start(rng: np.random.Generator, space: FreeSpace, cfg: RoomGenConfig) -> dict[str, Any]:
    """Uniform over the floor at least start_clearance_m from every wall (obstacles are
    placed afterwards and keep away from it); yaw uniform in [-pi, pi)."""
    cells = _start_cells(space, cfg)
    xy = cells[rng.integers(len(cells))] + rng.uniform(-0.5, 0.5, 2) * cfg.grid_m
    yaw = min(max(round(float(rng.uniform(-math.pi, math.pi)), YAW_DECIMALS), -3.1415), 3.1415)
    return {"position": [round(float(v), 3) + 0.0 for v in xy], "yaw": yaw + 0.0}


def _surfaces(rng, vertices, cfg: RoomGenConfig) -> tuple[dict[str, Any], float]:
    """Wall, floor and ceiling textures (file keys) and the plain fraction of the walls."""
    plain, fraction = _plain_edges(rng, vertices, cfg)
    textures = cfg.wall_textures
    walls = [{"edge": i, "texture": textures[rng.integers(len(textures))]}
             for i in range(len(vertices)) if i not in plain]  # fmt: skip
    names, probs = zip(*cfg.ceiling_texture_probs, strict=True)
    floor = cfg.floor_textures[rng.integers(len(cfg.floor_textures))]
    ceiling = names[int(rng.choice(len(names), p=np.asarray(probs) / sum(probs)))]
    surfaces = {"wall_texture": "plain", "walls": walls, "floor_texture": floor,
                "ceiling_texture": ceiling}  # fmt: skip
    return surfaces, fraction


def _plain_edges(rng, vertices, cfg: RoomGenConfig) -> tuple[set[int], float]:
    """A plain fraction of the wall length, uniform in ``plain_wall_fraction``: edges are
    visited in random order and made plain when that brings the plain length nearer the
    target without passing the range's top. Returns the plain edges and the fraction."""
    a, b = geo.polygon_edges(vertices)
    lengths = np.linalg.norm(b - a, axis=1)
    target = float(rng.uniform(*cfg.plain_wall_fraction)) * lengths.sum()
    cap = cfg.plain_wall_fraction[1] * lengths.sum()
    plain, total = set(), 0.0
    for edge in rng.permutation(len(lengths)):
        new = total + lengths[edge]
        if new <= cap and abs(new - target) < abs(total - target):
            plain.add(int(edge))
            total = new
    return plain, float(total / lengths.sum())


def _lighting(rng: np.random.Generator, cfg: RoomGenConfig) -> dict[str, float]:
    """Ambient and directional each uniform over their range (the loader allows [0, 1]),
    redrawn until their sum (the floor's brightness) is in ``total_light``: no black and no
    washed-out rooms."""
    for _ in range(100):
        amb, dirl = float(rng.uniform(*cfg.ambient)), float(rng.uniform(*cfg.directional))
        if cfg.total_light[0] <= amb + dirl <= cfg.total_light[1]:
            return {"ambient": round(amb, 3) + 0.0, "directional": round(dirl, 3) + 0.0}
    return {"ambient": 0.5, "directional": 0.5}


# --- YAML ----------------------------------------------------------------------------------


def _flow(value: object) -> str:
    """One-line YAML for plain data (flow style for collections), as PyYAML writes it: floats
    by ``repr`` (with PyYAML's ``.0`` before an exponent), identifier-like strings bare."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_flow(k)}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, float) and math.isfinite(value):
        text = repr(value)
        return text.replace("e", ".0e", 1) if "e" in text and "." not in text else text
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, str) and re.fullmatch(r"[a-z][a-z0-9_-]*", value) and value not in (
        "null", "true", "false", "yes", "no", "on", "off", "y", "n"):  # fmt: skip
        return value
    return yaml.safe_dump({"k": value}, width=10**6).strip()[len("k: ") :]


def _yaml_text(mapping: dict[str, Any], seed: int, outline: Outline, categories) -> str:
    """A comment header, then block style at the top level with one flow-style line per wall
    override and per obstacle (its category as a trailing comment), like the built-in files."""
    turn = (f"rotated {math.degrees(outline.rotation_rad):.1f} deg" if outline.rotated
            else "axis-aligned")  # fmt: skip
    lines = [
        f"# {mapping['name']}: generated by monoexplore.world.generator (version "
        f"{GENERATOR_VERSION}, seed {seed}): monoexplore rooms generate --seed {seed}",
        f"# {outline.shape}, {outline.across_m:.2f} m across, {turn}",
    ]
    for key, value in mapping.items():
        if key in ("walls", "obstacles") and value:
            notes = list(categories) if key == "obstacles" else [""] * len(value)
            lines.append(f"{key}:")
            for item, note in zip(value, notes, strict=True):
                lines.append(f"  - {_flow(item)}" + (f"  # {note}" if note else ""))
        else:
            lines.append(f"{key}: {_flow(value)}")
    return "\n".join(lines) + "\n"
