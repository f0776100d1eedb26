"""Analytic stand-ins for the MuJoCo scene and renderer, for fast exact tests.

:class:`FakeScene` implements :class:`~monoexplore.sim.interfaces.SceneQueries` for a floor at
z = 0, vertical wall planes, axis-aligned boxes (a desk) and a ceiling, with the hull modelled
as a vertical cylinder (radius ``hull_radius_m``, half-height ``hull_half_height_m``).
:class:`ConstantRenderer` implements :class:`~monoexplore.sim.interfaces.Renderer` with a
uniform image and remembers the poses it was asked to render.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monoexplore.geometry.camera import CameraModel
from monoexplore.sim.interfaces import Contact
from monoexplore.world.room import Texture


@dataclass(frozen=True)
class FakeWall:
    """A vertical plane through ``point`` (x, y); ``normal`` (x, y) points into the room."""

    point: tuple[float, float]
    normal: tuple[float, float]

    def distance(self, x: float, y: float) -> float:
        n = math.hypot(*self.normal)
        return ((x - self.point[0]) * self.normal[0] + (y - self.point[1]) * self.normal[1]) / n


@dataclass(frozen=True)
class FakeBox:
    """Axis-aligned box standing on the floor: footprint [xmin, xmax] x [ymin, ymax]."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float
    height: float
    texture: Texture = Texture.WOOD

    def contains_xy(self, x: float, y: float) -> bool:
        return self.xmin <= x <= self.xmax and self.ymin <= y <= self.ymax

    def closest_xy(self, x: float, y: float) -> tuple[float, float]:
        return min(max(x, self.xmin), self.xmax), min(max(y, self.ymin), self.ymax)


class FakeScene:
    """Floor z = 0 (``floor_texture``, ``plain`` where x < ``plain_below_x``), walls, boxes."""

    def __init__(
        self,
        walls: tuple[FakeWall, ...] = (FakeWall((3.0, 0.0), (-1.0, 0.0)),),
        boxes: tuple[FakeBox, ...] = (),
        ceiling_m: float = 2.7,
        floor_texture: Texture = Texture.CARPET,
        plain_below_x: float | None = None,
        hull_radius_m: float = 0.26,
        hull_half_height_m: float = 0.06,
    ) -> None:
        self.walls, self.boxes, self.ceiling_m = walls, boxes, ceiling_m
        self.floor_texture, self.plain_below_x = floor_texture, plain_below_x
        self.r, self.h = hull_radius_m, hull_half_height_m

    def hull_contacts(self, position: np.ndarray, yaw: float) -> list[Contact]:
        x, y, z = (float(v) for v in position)
        out: list[Contact] = []
        if z - self.h < 0.0:
            out.append(Contact(np.array([0.0, 0.0, 1.0]), self.h - z, "floor"))
        if z + self.h > self.ceiling_m:
            out.append(Contact(np.array([0.0, 0.0, -1.0]), z + self.h - self.ceiling_m, "ceiling"))
        for w in self.walls:
            pen = self.r - w.distance(x, y)
            if pen > 0.0:
                n = np.array([*w.normal, 0.0]) / math.hypot(*w.normal)
                out.append(Contact(n, pen, "wall"))
        for b in self.boxes:
            c = self._box_contact(b, x, y, z)
            if c is not None:
                out.append(c)
        return out

    def _box_contact(self, b: FakeBox, x: float, y: float, z: float) -> Contact | None:
        pen_top = b.height - (z - self.h)
        if pen_top <= 0.0:
            return None
        cx, cy = b.closest_xy(x, y)
        d = math.hypot(x - cx, y - cy)
        pen_side = self.r - d
        if pen_side <= 0.0:
            return None
        if d == 0.0 or pen_top < pen_side:
            return Contact(np.array([0.0, 0.0, 1.0]), pen_top, "obstacle")
        return Contact(np.array([(x - cx) / d, (y - cy) / d, 0.0]), pen_side, "obstacle")

    def _box_below(self, x: float, y: float, z: float) -> FakeBox | None:
        for b in self.boxes:
            if b.contains_xy(x, y) and z >= b.height:
                return b
        return None

    def range_down(self, position: np.ndarray, max_range_m: float = 6.0) -> float:
        x, y, z = (float(v) for v in position)
        b = self._box_below(x, y, z)
        r = z - (b.height if b is not None else 0.0)
        return r if 0.0 <= r <= max_range_m else math.nan

    def texture_below(self, position: np.ndarray) -> Texture:
        x, y, z = (float(v) for v in position)
        b = self._box_below(x, y, z)
        if b is not None:
            return b.texture
        if self.plain_below_x is not None and x < self.plain_below_x:
            return Texture.PLAIN
        return self.floor_texture

    def clearance(self, position: np.ndarray) -> float:
        """3-D distance from the hull centre to the nearest wall plane or box."""
        x, y, z = (float(v) for v in position)
        d = [w.distance(x, y) for w in self.walls]
        for b in self.boxes:
            cx, cy = b.closest_xy(x, y)
            d.append(math.sqrt((x - cx) ** 2 + (y - cy) ** 2 + max(0.0, z - b.height) ** 2))
        return min(d) if d else math.inf


class ConstantRenderer:
    """A uniform grey image of the camera's size; ``poses`` lists every ``T_world_cam`` asked."""

    def __init__(self, camera: CameraModel, value: int = 128) -> None:
        self._img = np.full((camera.height, camera.width, 3), value, dtype=np.uint8)
        self._img.flags.writeable = False
        self.poses: list[np.ndarray] = []

    def render(self, T_world_cam: np.ndarray) -> np.ndarray:
        self.poses.append(np.array(T_world_cam, dtype=float))
        return self._img
