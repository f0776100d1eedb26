"""Distance transforms (thesis §3.3.1 'safe flight', §5.3.1, Algorithm 4).

Three implementations of "distance from each cell to the nearest feature cell", in cells:

* :func:`dra_reference` — the dead-reckoning algorithm (Grevera 2004) exactly as Algorithm 4
  lays it out: a 3x3 window, one forward and one backward raster pass, propagating the
  nearest feature *point* and storing the true distance to it. Readable pure Python: slow.
* :func:`edt_reference` — SciPy's exact Euclidean transform, the reference DRA is tested on.
* :func:`edt_fast` — OpenCV's exact (``DIST_MASK_PRECISE``) transform, used in the hot path;
  tested equal to :func:`edt_reference`.

Bound (proved in docs/explore.md): EDT <= DRA <= chamfer(1, sqrt 2) <= 1.0824 * EDT.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import ndimage

from monoexplore.explore.config import DistanceMethod

DRA_MAX_RELATIVE_ERROR = math.sqrt(1.0 + (math.sqrt(2.0) - 1.0) ** 2) - 1.0  # 0.0824

_FORWARD = ((-1, -1, math.sqrt(2.0)), (0, -1, 1.0), (1, -1, math.sqrt(2.0)), (-1, 0, 1.0))
_BACKWARD = ((1, 0, 1.0), (-1, 1, math.sqrt(2.0)), (0, 1, 1.0), (1, 1, math.sqrt(2.0)))


def _dra_pass(d, px, py, xs, ys, window) -> None:
    """One DRA raster pass (Algorithm 4 lines 10-29 or 30-49), in place on lists."""
    h, w = len(d), len(d[0])
    for y in ys:
        for x in xs:
            for ox, oy, step in window:
                nx, ny = x + ox, y + oy
                if 0 <= nx < w and 0 <= ny < h and d[ny][nx] + step < d[y][x]:
                    px[y][x], py[y][x] = px[ny][nx], py[ny][nx]
                    d[y][x] = math.hypot(x - px[y][x], y - py[y][x])


def dra_reference(features: np.ndarray) -> np.ndarray:
    """Algorithm 4 (DRA): approximate distance (cells) to the nearest ``True`` cell.

    Algorithm 4 initialises every cell to infinity and never seeds the features (as printed,
    nothing would propagate); as in Grevera's DRA the feature cells start at d = 0 with
    themselves as nearest point (the printed last loop, d = 0 on features, is then a no-op).
    """
    feats = np.asarray(features, dtype=bool)
    h, w = feats.shape
    d = [[0.0 if feats[y, x] else math.inf for x in range(w)] for y in range(h)]
    px = [[x if feats[y, x] else -1 for x in range(w)] for y in range(h)]
    py = [[y if feats[y, x] else -1 for x in range(w)] for y in range(h)]
    _dra_pass(d, px, py, range(w), range(h), _FORWARD)
    _dra_pass(d, px, py, range(w - 1, -1, -1), range(h - 1, -1, -1), _BACKWARD)
    return np.array(d, dtype=float)


def edt_reference(features: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (cells) to the nearest ``True`` cell (SciPy); inf if none."""
    feats = np.asarray(features, dtype=bool)
    if not feats.any():
        return np.full(feats.shape, np.inf)
    return ndimage.distance_transform_edt(~feats)


def edt_fast(features: np.ndarray) -> np.ndarray:
    """Same as :func:`edt_reference` with OpenCV's exact transform (about 5x faster)."""
    feats = np.asarray(features, dtype=bool)
    if not feats.any():
        return np.full(feats.shape, np.inf)
    src = np.where(feats, 0, 255).astype(np.uint8)
    return cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(float)


def distance_transform(features: np.ndarray, method: DistanceMethod) -> np.ndarray:
    """Dispatch on the configured method (distances in cells)."""
    if method is DistanceMethod.DRA:
        return dra_reference(features)
    return edt_fast(features)


class DistanceMaps:
    """Distance (m) from every cell to the nearest obstacle and to the nearest unknown cell.

    Recomputed only when the occupancy map's ``version`` changes (thesis: "only when the
    point cloud changes").
    """

    def __init__(self, method: DistanceMethod, resolution_m: float) -> None:
        self.method = method
        self.resolution_m = resolution_m
        self.version = -1
        self.recomputations = 0
        self.obstacle_m = np.zeros((0, 0))
        self.unknown_m = np.zeros((0, 0))

    def update(self, obstacle: np.ndarray, unknown: np.ndarray, version: object) -> bool:
        """Recompute if ``version`` is new; True if it did."""
        if version == self.version:
            return False
        self.obstacle_m = distance_transform(obstacle, self.method) * self.resolution_m
        self.unknown_m = distance_transform(unknown, self.method) * self.resolution_m
        self.version = version
        self.recomputations += 1
        return True
