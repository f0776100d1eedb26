"""A tiny simulator-free scene for the SLAM tests: textured rectangles (a box room, optionally a
box inside) ray-cast into a *distorted* camera, so the whole pipeline (undistortion included)
sees what the drone would deliver. Also holds the scene's own self-tests.

Other SLAM test files import it: ``from test_slam_scene import ...``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from monoexplore.geometry.camera import CameraModel, ardrone_front_camera
from monoexplore.geometry.transforms import camera_pose_world
from monoexplore.messages import Header, Image

TEXEL_M = 0.01


def random_texture(shape: tuple[int, int], seed: int) -> np.ndarray:
    """High-contrast multi-scale texture (float32, 0-255): blurred noise octaves plus blobs."""
    rng = np.random.default_rng(seed)
    h, w = shape
    acc = np.zeros(shape, np.float32)
    for k, sigma in enumerate((24.0, 8.0, 3.0)):
        n = rng.standard_normal(shape).astype(np.float32)
        acc += cv2.GaussianBlur(n, (0, 0), sigma) * sigma ** 0.9 * (1.0 + 0.3 * k)
    img = np.clip(128 + acc / (acc.std() + 1e-6) * 45, 0, 255).astype(np.float32)
    for _ in range(h * w // 900):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        r = int(rng.integers(3, 9))
        cv2.circle(img, (x, y), r, float(rng.choice([15.0, 240.0])), -1)
    return cv2.GaussianBlur(img, (0, 0), 1.0)


@dataclass(frozen=True)
class Rect:
    """A textured rectangle ``origin + s*u + r*v``, s in [0, su], r in [0, sv] (metres)."""

    origin: np.ndarray
    u: np.ndarray  # unit
    v: np.ndarray  # unit
    su: float
    sv: float
    texture: np.ndarray  # (sv / TEXEL_M, su / TEXEL_M) float32


def box_faces(lo, hi, seed: int, inward: bool) -> list[Rect]:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    faces = []
    e = np.eye(3)
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        for val in (lo[axis], hi[axis]):
            o = lo.copy()
            o[axis] = val
            su, sv = hi[a] - lo[a], hi[b] - lo[b]
            tex = random_texture((int(sv / TEXEL_M) + 2, int(su / TEXEL_M) + 2), seed)
            seed += 1
            faces.append(Rect(o, e[a], e[b], su, sv, tex))
    del inward
    return faces


def _lookup(tex: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear texture samples at many points (remap needs maps below 32767 rows)."""
    n = len(x)
    cols = 1024
    rows = -(-n // cols)
    mx = np.zeros(rows * cols, np.float32)
    my = np.zeros(rows * cols, np.float32)
    mx[:n], my[:n] = x, y
    out = cv2.remap(tex, mx.reshape(rows, cols), my.reshape(rows, cols), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REFLECT)
    return out.ravel()[:n]


class SyntheticScene:
    """Ray-casting renderer of rectangles for a distorted pinhole camera."""

    def __init__(self, rects: list[Rect], camera: CameraModel, noise: float = 1.5,
                 seed: int = 0) -> None:
        self.rects = rects
        self.camera = camera
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        h, w = camera.height, camera.width
        uv = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 2).astype(float)
        xy = camera.undistort_points(uv)
        self._rays = np.column_stack([xy, np.ones(len(xy))])  # camera frame, one per pixel

    def render_depth(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(image float32, ray length) for a camera pose."""
        h, w = self.camera.height, self.camera.width
        d = (self._rays @ T_world_cam[:3, :3].T).astype(np.float32)
        c = T_world_cam[:3, 3]
        best_t = np.full(len(d), np.inf, np.float32)
        img = np.zeros(len(d), np.float32)
        for rect in self.rects:
            n = np.cross(rect.u, rect.v)
            if (rect.origin - c) @ n == 0.0:
                continue
            proj = d @ np.column_stack([rect.u, rect.v, n]).astype(np.float32)
            oc = c - rect.origin
            with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to the plane
                t = np.float32((rect.origin - c) @ n) / proj[:, 2]
                s = np.float32(oc @ rect.u) + t * proj[:, 0]
                r = np.float32(oc @ rect.v) + t * proj[:, 1]
            hit = (t > 1e-6) & (t < best_t) & (s >= 0) & (s <= rect.su) & (r >= 0) & (r <= rect.sv)
            if not hit.any():
                continue
            img[hit] = _lookup(rect.texture, s[hit] / TEXEL_M, r[hit] / TEXEL_M)
            best_t[hit] = t[hit]
        return img.reshape(h, w), best_t.reshape(h, w)

    def render(self, T_world_cam: np.ndarray) -> np.ndarray:
        """RGB uint8 (h, w, 3), with sensor noise."""
        img, _ = self.render_depth(T_world_cam)
        if self.noise > 0:
            img = img + self._rng.normal(0.0, self.noise, img.shape).astype(np.float32)
        g = np.clip(img, 0, 255).astype(np.uint8)
        return np.repeat(g[:, :, None], 3, axis=2)


def box_room(camera: CameraModel | None = None, size=(6.0, 5.0, 3.0), obstacle: bool = True,
             noise: float = 1.5) -> SyntheticScene:
    """A 6 x 5 x 3 m textured room (world x east, y north, z up), optionally with a box."""
    cam = camera or ardrone_front_camera()
    rects = box_faces((0, 0, 0), size, seed=10, inward=True)
    if obstacle:
        rects += box_faces((3.8, 1.6, 0.0), (4.6, 2.6, 1.4), seed=40, inward=False)
    return SyntheticScene(rects, cam, noise)


def pose(x: float, y: float, z: float, yaw: float, pitch: float = 0.0) -> np.ndarray:
    """T_world_cam of the front camera of a drone at (x, y, z) with the given yaw."""
    return camera_pose_world(np.array([x, y, z]), 0.0, pitch, yaw)


def image_msg(rgb: np.ndarray, seq: int, stamp_ns: int) -> Image:
    return Image(Header(seq, stamp_ns, "camera"), rgb)


def sideways_then_arc(n: int = 150) -> list[np.ndarray]:
    """A drone at 1.2 m looking at the east wall: slide 0.4 m sideways (initialisation), then
    an arc that turns +-35 deg while translating, then back."""
    out = []
    for i in range(n):
        s = i / (n - 1)
        if s < 0.25:
            y, yaw, x = 2.0 + 1.6 * s, 0.0, 1.5
        else:
            u = (s - 0.25) / 0.75
            y = 2.4 + 0.8 * math.sin(2 * math.pi * u)
            x = 1.5 + 0.6 * math.sin(math.pi * u)
            yaw = math.radians(35.0) * math.sin(2 * math.pi * u)
        out.append(pose(x, y, 1.2 + 0.1 * math.sin(3 * s), yaw))
    return out


# --- self-tests of the scene -------------------------------------------------------------------


def test_scene_projection_matches_camera_model() -> None:
    """A textured point's pixel from the renderer's depth equals CameraModel.project."""
    scene = box_room(obstacle=False, noise=0.0)
    T = pose(1.5, 2.5, 1.2, 0.2)
    _, depth = scene.render_depth(T)
    cam = scene.camera
    u, v = 400, 120
    ray = np.append(cam.undistort_points(np.array([[u, v]], float))[0], 1.0)
    p_cam = ray * float(depth[v, u])
    back = cam.project(p_cam[None])[0]
    assert np.allclose(back, [u, v], atol=1e-2)
    p_world = T[:3, :3] @ p_cam + T[:3, 3]
    assert abs(p_world[0] - 6.0) < 1e-4  # the east wall


def test_scene_renders_textured_frames() -> None:
    scene = box_room()
    rgb = scene.render(pose(1.5, 2.5, 1.2, 0.0))
    assert rgb.shape == (360, 640, 3) and rgb.dtype == np.uint8
    assert rgb.std() > 20
