"""The floor-plane test (explore/floor_view.py) on rendered two-view cases with known answers:
a textured floor is proven where it is seen, a textured table top 0.5 m up and a plain floor
never are, and a pure rotation proves nothing."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from monoexplore.errors import ConfigError
from monoexplore.explore.floor_view import FloorView, FloorViewConfig
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.geometry.transforms import R_BODY_CAM, make_T, rpy_to_matrix

CAM = ardrone_front_camera()
TEX_RES = 0.01  # texture: 1 cm per texel over [-2, 8] x [-5, 5] m
TABLE = (3.0, 3.8, -0.6, 0.6, 0.5)  # x0, x1, y0, y1, height of a textured table top


def texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 255, (1000, 1000)).astype(np.float32)
    return cv2.GaussianBlur(t, (0, 0), 2.0) * 3.0 - 255.0  # ~uniform contrast, 2 cm grain


def camera_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return make_T(rpy_to_matrix(0.0, 0.0, yaw) @ R_BODY_CAM, np.array([x, y, z]))


def render(T_map_cam: np.ndarray, tex: np.ndarray, table: bool, plain: bool = False
           ) -> np.ndarray:
    """A distorted grey image of the floor (and the table top) under ``T_map_cam``."""
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    px = np.stack([u.ravel(), v.ravel()], axis=1).astype(float)
    rays = np.hstack([CAM.undistort_points(px), np.ones((len(px), 1))]) @ T_map_cam[:3, :3].T
    c = T_map_cam[:3, 3]
    out = np.full(len(px), 128.0, dtype=np.float32)
    down = rays[:, 2] < -1e-6
    t_floor = np.where(down, -c[2] / np.where(down, rays[:, 2], -1.0), 0.0)
    hit = c + t_floor[:, None] * rays
    if table:
        x0, x1, y0, y1, h = TABLE
        t_top = np.where(down, (h - c[2]) / np.where(down, rays[:, 2], -1.0), 0.0)
        top = c + t_top[:, None] * rays
        on = down & (top[:, 0] >= x0) & (top[:, 0] <= x1) & (top[:, 1] >= y0) & (top[:, 1] <= y1)
        # a solid box: its front face (x = x0, the one a camera at x < x0 and y0 < y < y1
        # sees) hides what is behind it; texture coordinates on it are (y, z)
        fwd = rays[:, 0] > 1e-6
        t_face = np.where(fwd, (x0 - c[0]) / np.where(fwd, rays[:, 0], 1.0), np.inf)
        face = c + np.where(np.isfinite(t_face), t_face, 0.0)[:, None] * rays
        on_face = (fwd & ~on & (face[:, 1] >= y0) & (face[:, 1] <= y1) & (face[:, 2] >= 0.0)
                   & (face[:, 2] <= h))
        hit[on] = top[on] + np.array([0.37, 0.21, 0.0])  # its own grain
        hit[on_face] = np.stack([face[on_face, 1] + 4.0, face[on_face, 2] - 2.0,
                                 np.zeros(int(on_face.sum()))], axis=1)
    if not plain:
        mx = ((hit[:, 0] + 2.0) / TEX_RES).astype(np.float32)
        my = ((hit[:, 1] + 5.0) / TEX_RES).astype(np.float32)
        shape = (CAM.height, CAM.width)
        vals = cv2.remap(tex, mx.reshape(shape), my.reshape(shape), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=128.0).ravel()
        out = np.where(down, vals, out)
    return np.clip(out, 0, 255).reshape(CAM.height, CAM.width).astype(np.uint8)


def floor_points_of(poses: list[np.ndarray], table: bool = False, plain: bool = False,
                    cfg: FloorViewConfig | None = None) -> np.ndarray:
    tex = texture()
    fv = FloorView(CAM, cfg or FloorViewConfig())
    pts = np.zeros((0, 3))
    for i, T in enumerate(poses):
        pts = fv.add(fv.prepare(render(T, tex, table, plain), i * 200_000_000, T))
    return pts


def in_table(p: np.ndarray, margin: float = 0.0) -> np.ndarray:
    x0, x1, y0, y1, _ = TABLE
    return ((p[:, 0] >= x0 - margin) & (p[:, 0] <= x1 + margin) & (p[:, 1] >= y0 - margin)
            & (p[:, 1] <= y1 + margin))


SIDEWAYS = [camera_pose(0.0, 0.0, 1.1, 0.0), camera_pose(0.0, 0.4, 1.1, 0.0)]
FORWARD = [camera_pose(0.0, 0.0, 1.1, 0.0), camera_pose(0.5, 0.0, 1.1, 0.0)]


@pytest.mark.parametrize("poses", [SIDEWAYS, FORWARD], ids=["sideways", "forward"])
def test_textured_floor_is_proven_on_the_floor(poses: list[np.ndarray]) -> None:
    pts = floor_points_of(poses)
    # one point per 5 cm bin of proven floor; moving along the axis, the centre of the image
    # has little parallax and stays unproven
    assert len(pts) > (1000 if poses is SIDEWAYS else 100)
    assert np.all((pts[:, 2] > 0.0) & (pts[:, 2] <= 0.2 * 6.0 / 8.0 + 1e-9))
    d = np.hypot(pts[:, 0] - poses[-1][0, 3], pts[:, 1] - poses[-1][1, 3])
    # the level camera sees the floor from ~2.4 m (its lowest image row) to max_range_m
    assert d.min() > 2.2 and d.max() <= 5.0 + 1e-9


@pytest.mark.parametrize("poses", [SIDEWAYS, FORWARD], ids=["sideways", "forward"])
def test_a_textured_table_top_is_never_floor(poses: list[np.ndarray]) -> None:
    pts = floor_points_of(poses, table=True)
    assert len(pts) > (500 if poses is SIDEWAYS else 50)
    # nothing deeper than 0.1 m inside the box (the grid's rays keep their last 2 cells,
    # 0.2 m, unknown: the published grid never calls a box cell free)
    assert not in_table(pts, margin=-0.1).any()
    # the floor behind the table is hidden from 1.1 m; what is proven lies in front of it
    # or beside it (its shadow on the floor plane starts at x1 and is not claimed either)
    behind = (pts[:, 0] > TABLE[1]) & (np.abs(pts[:, 1]) < 0.3)
    assert not behind.any()


def test_a_plain_floor_proves_nothing() -> None:
    assert len(floor_points_of(SIDEWAYS, plain=True)) == 0


def test_pure_rotation_proves_nothing() -> None:
    """No baseline: every plane maps alike (the infinite homography)."""
    poses = [camera_pose(0.0, 0.0, 1.1, 0.0), camera_pose(0.0, 0.0, 1.1, math.radians(8))]
    assert len(floor_points_of(poses)) == 0


def test_a_low_camera_proves_nothing() -> None:
    poses = [camera_pose(0.0, 0.0, 0.4, 0.0), camera_pose(0.0, 0.4, 0.4, 0.0)]
    assert len(floor_points_of(poses)) == 0


def test_partner_is_the_longest_baseline_within_limits() -> None:
    fv = FloorView(CAM, FloorViewConfig(min_baseline_m=0.2, max_baseline_m=1.0))
    img = np.zeros((CAM.height, CAM.width), np.uint8)
    for i, y in enumerate((0.0, 0.5, 0.9, 1.3)):
        fv.frames.append(fv.prepare(img, i * 100_000_000, camera_pose(0.0, y, 1.1, 0.0)))
    b = fv.prepare(img, 500_000_000, camera_pose(0.0, 1.4, 1.1, 0.0))
    a = fv.pick_partner(b)
    assert a is not None and a.T_map_cam[1, 3] == pytest.approx(0.5)  # 0.9 m; 1.4 m too far


@pytest.mark.parametrize("kw", [{"window_px": 4}, {"min_ncc": 0.0}, {"alt_heights_m": ()},
                                {"min_baseline_m": 2.0}, {"max_range_m": -1.0}])
def test_bad_config_is_refused(kw: dict) -> None:
    with pytest.raises(ConfigError):
        FloorViewConfig(**kw)
