"""``bench render``: how long one camera frame costs (pinhole render + distortion remap +
noise), and ``render_view`` for looking at a single frame (``monoexplore render``)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import cv2
import numpy as np

from monoexplore.errors import MonoexploreError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.geometry.transforms import camera_pose_world
from monoexplore.sim.render import MujocoRenderer
from monoexplore.sim.scene import RoomScene
from monoexplore.world import load_room
from monoexplore.world.geometry import point_in_polygon
from monoexplore.world.room import Room

WARMUP_FRAMES = 5


def sample_free_poses(
    room: Room,
    scene: RoomScene,
    n: int,
    rng: np.random.Generator,
    z_range_m: tuple[float, float] = (0.8, 1.8),
    min_clearance_m: float = 0.3,
) -> np.ndarray:
    """``n`` camera poses ``(x, y, z, yaw)`` uniformly in the room's free space: inside the
    outline, at least ``min_clearance_m`` from walls and obstacles, any yaw."""
    xmin, ymin, xmax, ymax = room.bounds()
    out: list[np.ndarray] = []
    for _ in range(1000):
        m = max(4 * n, 64)
        cand = np.column_stack(
            [
                rng.uniform(xmin, xmax, m),
                rng.uniform(ymin, ymax, m),
                rng.uniform(*z_range_m, m),
                rng.uniform(-math.pi, math.pi, m),
            ]
        )
        cand = cand[point_in_polygon(cand[:, :2], room.outline)]
        ok = [c for c in cand if scene.clearance(c[:3]) >= min_clearance_m]
        out.extend(ok)
        if len(out) >= n:
            return np.asarray(out[:n])
    raise MonoexploreError(f"room '{room.name}': found no free space for camera poses")


def bench_render(room_spec: str, frames: int, json_path: str | None, seed: int = 0) -> dict:
    """Time ``MujocoRenderer.render`` on ``frames`` random free-space poses of ``room_spec``
    (after ``WARMUP_FRAMES``); returns (and writes, if ``json_path``) the figures."""
    if frames < 1:
        raise MonoexploreError(f"frames must be >= 1, got {frames}")
    room = load_room(room_spec)
    t_scene = time.perf_counter()
    scene = RoomScene(room)  # every wall's and obstacle's texture is generated here
    scene_build_ms = (time.perf_counter() - t_scene) * 1e3
    camera = ardrone_front_camera()
    rng = np.random.default_rng(seed)
    poses = sample_free_poses(room, scene, frames + WARMUP_FRAMES, rng)
    times_ms = []
    with MujocoRenderer(scene, camera, seed=seed) as renderer:
        for k, (x, y, z, yaw) in enumerate(poses):
            T = camera_pose_world(np.array([x, y, z]), 0.0, 0.0, yaw)
            t0 = time.perf_counter_ns()
            renderer.render(T)
            if k >= WARMUP_FRAMES:
                times_ms.append((time.perf_counter_ns() - t0) / 1e6)
    t = np.asarray(times_ms)
    result = {
        "room": room.name,
        "frames": int(frames),
        "width": camera.width,
        "height": camera.height,
        "render_ms_p50": round(float(np.percentile(t, 50)), 3),
        "render_ms_p95": round(float(np.percentile(t, 95)), 3),
        "render_ms_mean": round(float(t.mean()), 3),
        "scene_build_ms": round(scene_build_ms, 1),  # textures and geometry, once per room
        "backend": "mujoco-egl",
        "mujoco_version": _mujoco_version(),
    }
    if json_path is not None:
        Path(json_path).write_text(json.dumps(result, indent=2) + "\n")
    return result


def render_view(
    room_spec: str, x: float, y: float, z: float, yaw: float, out_png: str
) -> np.ndarray:
    """Render the front camera at world ``(x, y, z)`` (m) looking along ``yaw`` (rad), roll =
    pitch = 0, camera at the body origin; writes ``out_png`` and returns the RGB image."""
    values = {"x": x, "y": y, "z": z, "yaw": yaw}
    bad = [k for k, v in values.items() if not math.isfinite(float(v))]
    if bad:
        raise MonoexploreError(f"render_view: {', '.join(bad)} must be finite numbers")
    scene = RoomScene(load_room(room_spec))
    with MujocoRenderer(scene, ardrone_front_camera()) as renderer:
        img = renderer.render(camera_pose_world(np.array([x, y, z], dtype=float), 0.0, 0.0, yaw))
    if not cv2.imwrite(str(out_png), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise MonoexploreError(f"render_view: could not write '{out_png}'")
    return img


def _mujoco_version() -> str:
    from monoexplore.sim.mujoco_gl import mujoco

    return str(mujoco.__version__)
