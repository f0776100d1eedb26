"""Blank view: the camera looking at something it cannot map (issue 11; ours).

A monocular map is missing exactly what has no texture, so free space is only ever proven by
rays to measured points. This cue covers the other half: *noticing* a featureless surface
close ahead. With a level camera at height h the bottom image rows look at the floor about
``h / tan(vertical half-FOV)`` (~2.3 m at 1.1 m) ahead; the floor is textured, so when the
lower-central part of the image shows no texture at all, something plain stands closer than
that in front of the drone (a clean wall, a plain counter or cabinet door) -- or the light is
too poor to see. Either way, flying forward is not safe.

``blank_fraction`` is the share of blocks in that window whose grey-level spread is below a
threshold (sensor noise alone stays below it; any printed texture is far above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.errors import ConfigError


@dataclass(frozen=True, slots=True)
class BlankViewConfig:
    block_px: int = 32  # analysis blocks (full-resolution pixels)
    min_block_std: float = 6.0  # grey-level std below this: no texture in the block
    rows: tuple[float, float] = (0.75, 1.0)  # window: the bottom quarter (floor ~2.3-3 m) ...
    cols: tuple[float, float] = (0.2, 0.8)  # ... central 60 % of the width
    blank_fraction_stop: float = 0.9  # at least this share of blocks blank: stop forward
    # the map contradicts a blank view when it is navigable along the camera axis this far
    conflict_free_m: float = 2.5
    check_range_m: float = 3.0  # ... (looked up to here); then its cells from withdraw_from_m
    withdraw_from_m: float = 0.4  # to check_range_m within withdraw_half_deg of the axis are
    withdraw_half_deg: float = 15.0  # no longer navigable (the surface is somewhere there)

    def __post_init__(self) -> None:
        if self.block_px < 4 or not math.isfinite(self.min_block_std) or self.min_block_std <= 0:
            raise ConfigError("blank_view: block_px >= 4 and min_block_std > 0 required")
        for name in ("rows", "cols"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo < hi <= 1.0:
                raise ConfigError(f"blank_view.{name} must be 0 <= lo < hi <= 1")
        if not 0.0 < self.blank_fraction_stop <= 1.0:
            raise ConfigError("blank_view.blank_fraction_stop must be in (0, 1]")
        if not 0 <= self.withdraw_from_m < self.conflict_free_m <= self.check_range_m:
            raise ConfigError("blank_view: need 0 <= withdraw_from_m < conflict_free_m <= "
                              "check_range_m")


def block_std(grey: np.ndarray, block_px: int) -> np.ndarray:
    """Grey-level standard deviation of each whole ``block_px`` square block, (rows, cols)."""
    g = np.asarray(grey, dtype=np.float32)
    h, w = (g.shape[0] // block_px) * block_px, (g.shape[1] // block_px) * block_px
    b = g[:h, :w].reshape(h // block_px, block_px, w // block_px, block_px)
    return b.std(axis=(1, 3))


def to_grey(data: np.ndarray) -> np.ndarray:
    a = np.asarray(data)
    if a.ndim == 3:
        return cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
    return a


def blank_fraction(data: np.ndarray, cfg: BlankViewConfig | None = None) -> float:
    """Share of blank blocks in the lower-central window of an image (0 textured ... 1 blank)."""
    c = cfg or BlankViewConfig()
    std = block_std(to_grey(data), c.block_px)
    n_r, n_c = std.shape
    r0, r1 = int(c.rows[0] * n_r), max(math.ceil(c.rows[1] * n_r), int(c.rows[0] * n_r) + 1)
    c0, c1 = int(c.cols[0] * n_c), max(math.ceil(c.cols[1] * n_c), int(c.cols[0] * n_c) + 1)
    window = std[r0:r1, c0:c1]
    return float((window < c.min_block_std).mean()) if window.size else 0.0
