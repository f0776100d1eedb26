"""Grid geometry and the drone pose the exploration cores see (map frame, metres, radians).

Cells are indexed ``(row, col)`` with ``row`` along map y and ``col`` along map x, as in
``nav_msgs/OccupancyGrid``; ``origin_xy`` is the map-frame corner of cell (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monoexplore.errors import SensorError
from monoexplore.explore.config import GridConfig
from monoexplore.geometry.transforms import quat_to_rpy
from monoexplore.messages import PoseStamped


@dataclass(frozen=True, slots=True)
class DronePose:
    """Fused drone pose in the map frame: position (m) and yaw (rad, CCW from map x)."""

    x: float
    y: float
    z: float
    yaw: float
    stamp_ns: int = 0

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.x, self.y, self.z, self.yaw)):
            raise SensorError(f"drone pose must be finite, got {self!r}")

    @property
    def yaw_deg(self) -> float:
        return math.degrees(self.yaw)

    @classmethod
    def from_pose_stamped(cls, msg: PoseStamped) -> DronePose:
        """Yaw from the quaternion (thesis eq. 5.2); roll and pitch are dropped."""
        _, _, yaw = quat_to_rpy(msg.orientation)
        x, y, z = msg.position
        return cls(float(x), float(y), float(z), float(yaw), msg.header.stamp_ns)


@dataclass(frozen=True, slots=True)
class GridGeometry:
    """Where the cells are: size, resolution and origin."""

    width: int
    height: int
    resolution_m: float
    origin_xy: tuple[float, float]

    @classmethod
    def from_config(cls, cfg: GridConfig) -> GridGeometry:
        return cls(cfg.width_cells, cfg.height_cells, cfg.resolution_m, tuple(cfg.origin_xy_m))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell containing map point (x, y); may lie outside the grid."""
        col = math.floor((x - self.origin_xy[0]) / self.resolution_m)
        row = math.floor((y - self.origin_xy[1]) / self.resolution_m)
        return row, col

    def cells_of(self, xy: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`cell_of`: (N, 2) map points -> (N, 2) int (row, col)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        rc = np.floor((xy[:, ::-1] - np.array(self.origin_xy[::-1])) / self.resolution_m)
        return rc.astype(np.int64)

    def centre_of(self, row: float, col: float) -> tuple[float, float]:
        """Map-frame (x, y) of a cell's centre."""
        r = self.resolution_m
        return (self.origin_xy[0] + (col + 0.5) * r, self.origin_xy[1] + (row + 0.5) * r)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of every cell centre, each of shape ``(height, width)``."""
        r = self.resolution_m
        xs = self.origin_xy[0] + (np.arange(self.width) + 0.5) * r
        ys = self.origin_xy[1] + (np.arange(self.height) + 0.5) * r
        return np.meshgrid(xs, ys)

    def inside(self, row: int | np.ndarray, col: int | np.ndarray) -> bool | np.ndarray:
        return (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)
