"""Room outlines for the procedural generator (``world/generator.py``): rectangle, L, T and U
floor plans of a given size ("across" = the outline's diameter, the largest distance between
two vertices), with every arm and notch at least ``min_feature_m`` wide.

Each shape is first built axis-aligned in metres inside a ``W x D`` bounding box (``W`` the
long side) whose diagonal is the target diameter, then scaled up to exactly that diameter
(only the T needs it: its diameter is shorter than its box diagonal, so scaling can only
widen its features), turned (a multiple of 90 degrees, or a uniform angle for a rotated room),
moved so that its bounding box starts at (0, 0) and rounded to the millimetre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SHAPES = ("rectangle", "L", "T", "U")
COORD_DECIMALS = 3  # outline and obstacle coordinates are written in whole millimetres
_FALLBACK = {"U": "L", "T": "L", "L": "rectangle", "rectangle": "rectangle"}


@dataclass(frozen=True)
class OutlineSpec:
    """What :func:`sample_outline` needs from the generator's configuration."""

    aspect: tuple[float, float]  # short / long side of the bounding box
    min_feature_m: float  # narrowest arm or notch
    min_room_width_m: float  # narrowest rectangle room


@dataclass(frozen=True)
class Outline:
    shape: str
    across_m: float  # target diameter
    rotated: bool  # turned by an arbitrary angle (else a multiple of 90 degrees)
    rotation_rad: float  # the turn applied; the room's axes are at rotation_rad mod pi/2
    vertices: tuple[tuple[float, float], ...]  # CCW, rounded to the millimetre


def diameter(points: np.ndarray) -> float:
    """Largest distance between two of the points (N, 2)."""
    p = np.asarray(points, dtype=float)
    return float(np.max(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)))


def sample_outline(
    rng: np.random.Generator, shape: str, across_m: float, rotated: bool, spec: OutlineSpec
) -> Outline:
    """One outline of ``shape`` (or the next simpler shape if it cannot be that small)."""
    poly = _shape_polygon(rng, shape, across_m, spec)
    while poly is None:  # too small for this shape: U/T -> L -> rectangle (always feasible)
        shape = _FALLBACK[shape]
        poly = _shape_polygon(rng, shape, across_m, spec)
    poly = poly * (across_m / diameter(poly))
    angle = float(rng.uniform(-math.pi, math.pi) if rotated else 0.5 * math.pi * rng.integers(4))
    return Outline(shape, across_m, rotated, angle, _place(poly, angle, rotated))


def _box(rng, across_m: float, min_short: float, min_long: float, aspect) -> tuple | None:
    """(W, D) with W >= D, W^2 + D^2 = across^2 and D/W uniform over the part of ``aspect``
    that gives D >= min_short and W >= min_long; None if no ratio does."""
    if across_m <= max(min_short, min_long):
        return None
    lo = max(aspect[0], min_short / math.sqrt(across_m**2 - min_short**2))
    hi = min(aspect[1], 1.0, math.sqrt((across_m / min_long) ** 2 - 1.0))
    if lo > hi:
        return None
    a = float(rng.uniform(lo, hi))
    w = across_m / math.sqrt(1.0 + a * a)
    return w, a * w


def _shape_polygon(rng, shape: str, across_m: float, spec: OutlineSpec) -> np.ndarray | None:
    f = spec.min_feature_m
    if shape == "rectangle":
        wd = _box(rng, across_m, spec.min_room_width_m, spec.min_room_width_m, spec.aspect)
        return None if wd is None else _rectangle(*wd)
    need_long = 2 * f if shape == "L" else 3 * f
    wd = _box(rng, across_m, 2 * f, need_long, spec.aspect)
    if wd is None:
        return None
    build = {"L": _l_shape, "T": _t_shape, "U": _u_shape}[shape]
    return build(rng, wd[0], wd[1], f)


def _rectangle(w: float, d: float) -> np.ndarray:
    return np.array([[0, 0], [w, 0], [w, d], [0, d]], dtype=float)


def _l_shape(rng, w: float, d: float, f: float) -> np.ndarray:
    """A rectangle with its north-east corner cut away (notch nw x nd)."""
    nw, nd = rng.uniform(f, w - f), rng.uniform(f, d - f)
    return np.array([[0, 0], [w, 0], [w, d - nd], [w - nw, d - nd], [w - nw, d], [0, d]])


def _t_shape(rng, w: float, d: float, f: float) -> np.ndarray:
    """A bar along the north wall with a stem (x0..x1, depth nd) hanging south."""
    stem = rng.uniform(f, w - 2 * f)
    x0 = rng.uniform(f, w - stem - f)
    x1, nd = x0 + stem, rng.uniform(f, d - f)
    return np.array(
        [[x0, 0], [x1, 0], [x1, nd], [w, nd], [w, d], [0, d], [0, nd], [x0, nd]], dtype=float
    )


def _u_shape(rng, w: float, d: float, f: float) -> np.ndarray:
    """A rectangle with a courtyard (g0..g1, depth gd) cut into its north side."""
    gap = rng.uniform(f, w - 2 * f)
    g0 = rng.uniform(f, w - gap - f)
    g1, gd = g0 + gap, rng.uniform(f, d - f)
    return np.array(
        [[0, 0], [w, 0], [w, d], [g1, d], [g1, d - gd], [g0, d - gd], [g0, d], [0, d]], dtype=float
    )


def _place(poly: np.ndarray, angle: float, rotated: bool) -> tuple[tuple[float, float], ...]:
    """Turn by ``angle`` about the origin (exactly, by coordinate swaps, for a multiple of 90
    degrees), move the bounding box to start at (0, 0), round to the millimetre."""
    if rotated:
        c, s = math.cos(angle), math.sin(angle)
        turned = poly @ np.array([[c, s], [-s, c]])
    else:
        turned = poly.copy()
        for _ in range(round(angle / (0.5 * math.pi)) % 4):
            turned = np.stack([-turned[:, 1], turned[:, 0]], axis=1)
    turned = turned - turned.min(axis=0)
    return tuple(
        (round(float(x), COORD_DECIMALS) + 0.0, round(float(y), COORD_DECIMALS) + 0.0)
        for x, y in turned
    )
