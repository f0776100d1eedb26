"""Seams inside the simulator, so rendering, geometry queries and dynamics can be developed,
tested and swapped separately (e.g. a fake scene in dynamics tests)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from monoexplore.world.room import Texture


@dataclass(frozen=True)
class Contact:
    """A contact between the drone hull and a room surface.

    ``normal`` is a unit vector pointing from the surface towards the drone (world frame);
    ``penetration_m`` >= 0 is how deep the hull is in; ``surface`` names what was hit
    (``wall``, ``floor``, ``ceiling``, ``obstacle``).
    """

    normal: np.ndarray
    penetration_m: float
    surface: str


class FrameLost(Exception):
    """A pipelined renderer could not deliver a frame it had accepted (its worker died,
    issue 14): the camera dropped that frame."""


class Renderer(Protocol):
    def render(self, T_world_cam: np.ndarray) -> np.ndarray:
        """RGB uint8 image (h, w, 3) seen by a camera at pose ``T_world_cam`` (4x4, optical
        frame: z forward, x right, y down), *distorted* by the camera model."""
        ...


class SceneQueries(Protocol):
    def hull_contacts(self, position: np.ndarray, yaw: float) -> list[Contact]:
        """Contacts of the drone hull (centre ``position``, world frame) with the room."""
        ...

    def range_down(self, position: np.ndarray, max_range_m: float = 6.0) -> float:
        """Distance from ``position`` straight down to the first surface (floor or obstacle
        top); NaN if nothing within ``max_range_m``."""
        ...

    def texture_below(self, position: np.ndarray) -> Texture:
        """Texture of the surface straight below ``position`` (for optical-flow quality)."""
        ...

    def clearance(self, position: np.ndarray) -> float:
        """Distance from ``position`` to the nearest wall or obstacle (not floor/ceiling)."""
        ...
