"""Pure functions turning bus messages into what the page draws (no I/O, no threads)."""

from __future__ import annotations

import base64
import math

import cv2
import numpy as np

from monoexplore.geometry.camera import CameraModel
from monoexplore.geometry.transforms import R_BODY_CAM, make_T, quat_to_matrix
from monoexplore.messages import GridCells, Image, OccupancyGrid, PoseStamped

#: RGBA colours of the 2-D map (unknown / free / occupied / visited)
UNKNOWN, FREE, OCCUPIED, VISITED = (60, 64, 72, 255), (236, 240, 244, 255), (20, 20, 24, 255), (
    120, 190, 255, 255)
OCCUPIED_ABOVE = 33  # thesis §5.2.2: a cell is an obstacle above probability 1/3


def grid_rgba(grid: OccupancyGrid, visited: GridCells | None = None) -> np.ndarray:
    """The grid as an RGBA image, north (+y) up: row 0 of the image is the grid's last row."""
    d = np.asarray(grid.data, dtype=np.int16).reshape(grid.height, grid.width)
    img = np.empty((grid.height, grid.width, 4), np.uint8)
    img[:] = UNKNOWN
    img[(d >= 0) & (d <= OCCUPIED_ABOVE)] = FREE
    img[d > OCCUPIED_ABOVE] = OCCUPIED
    if visited is not None and len(visited.cells):
        ij = np.floor((np.asarray(visited.cells)[:, :2] - grid.origin_xy) / grid.resolution_m)
        ij = ij.astype(int)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < grid.width) & (ij[:, 1] >= 0) & (
            ij[:, 1] < grid.height)
        cols, rows = ij[ok, 0], ij[ok, 1]
        keep = d[rows, cols] <= OCCUPIED_ABOVE
        img[rows[keep], cols[keep]] = VISITED
    return img[::-1]


def known_bounds(grid: OccupancyGrid, margin_m: float = 1.0) -> list[float] | None:
    """[x0, y0, x1, y1] of the known cells (map frame) plus a margin, or None if none."""
    d = np.asarray(grid.data).reshape(grid.height, grid.width)
    rows, cols = np.nonzero(d >= 0)
    if not len(rows):
        return None
    ox, oy, r = grid.origin_xy[0], grid.origin_xy[1], grid.resolution_m
    return [ox + cols.min() * r - margin_m, oy + rows.min() * r - margin_m,
            ox + (cols.max() + 1) * r + margin_m, oy + (rows.max() + 1) * r + margin_m]


def free_area_m2(grid: OccupancyGrid) -> float:
    d = np.asarray(grid.data)
    return float(((d >= 0) & (d <= OCCUPIED_ABOVE)).sum()) * grid.resolution_m ** 2


def png_b64(rgba: np.ndarray) -> str:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    assert ok
    return base64.b64encode(buf.tobytes()).decode("ascii")


def jpeg_bytes(img: Image, quality: int) -> bytes:
    data = np.asarray(img.data)
    bgr = data if data.ndim == 2 else cv2.cvtColor(data, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    assert ok
    return buf.tobytes()


def project_map_points(points_world: np.ndarray, T_world_cam: np.ndarray, camera: CameraModel,
                       max_n: int) -> np.ndarray:
    """Map points (SLAM frame) seen from the tracked pose: distorted pixels (N, 2) inside the
    image, in front of the camera (eq. 3.21) -- the set the tracker searched in this frame."""
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    if not len(pts):
        return np.zeros((0, 2))
    T_cw = np.linalg.inv(T_world_cam)
    pc = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
    pc = pc[pc[:, 2] > 0.05]
    if not len(pc):
        return np.zeros((0, 2))
    px = camera.project(pc)
    inside = (px[:, 0] >= 0) & (px[:, 0] < camera.width) & (px[:, 1] >= 0) & (
        px[:, 1] < camera.height)
    px = px[inside]
    return px[:: max(1, math.ceil(len(px) / max_n))]


def camera_T_from_body_pose(pose: PoseStamped) -> np.ndarray:
    """``T_map_cam`` of the front camera for a body pose in the map frame (camera at the
    body origin, optical axes ``R_BODY_CAM``)."""
    return make_T(quat_to_matrix(pose.orientation) @ R_BODY_CAM, np.asarray(pose.position))


def subsample(points: np.ndarray, max_n: int) -> np.ndarray:
    """Every k-th row so that at most ``max_n`` remain (deterministic)."""
    return points[:: max(1, math.ceil(len(points) / max_n))]


def yaw_from_quat(q: tuple[float, float, float, float]) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def rounded(a: np.ndarray, decimals: int = 2) -> list:
    """A JSON-ready nested list with finite values rounded (NaN -> None)."""
    r = np.round(np.asarray(a, dtype=float), decimals)
    return [[None if not math.isfinite(v) else v for v in row] for row in r.tolist()] if (
        r.ndim == 2) else [None if not math.isfinite(v) else v for v in r.tolist()]


def _finite(v: float | None, nd: int = 4) -> float | None:
    return round(float(v), nd) if v is not None and math.isfinite(v) else None
