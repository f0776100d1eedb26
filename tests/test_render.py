"""MujocoRenderer: textured views have features, plain ones do not, geometry matches the camera
model to ~1 px, images are deterministic, orientation is upright and unmirrored."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import monoexplore.sim.render as render_mod
import monoexplore.sim.scene as scene_mod
from monoexplore.bench.render import bench_render, render_view
from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.camera import CameraModel, ardrone_front_camera
from monoexplore.geometry.transforms import camera_pose_world, invert_T, transform_points
from monoexplore.sim.render import (
    AutoExposure,
    ExposureConfig,
    MujocoRenderer,
    PixelNoise,
    RenderBackendError,
    border_pixels,
    covering_pinhole,
    distortion_map,
    mujoco_camera_matrix,
)
from monoexplore.sim.scene import RoomScene
from monoexplore.world.room import BoxObstacle, Room, StartPose, Texture, WallOverride

CAM = ardrone_front_camera()
FAST = cv2.FastFeatureDetector_create(threshold=20)
DESK = BoxObstacle((1.5, 3.8), (1.2, 0.6), 0.75, 0.0, Texture.WOOD)


def room(walls: tuple[WallOverride, ...] = ()) -> Room:
    """6 x 5 m, plain walls unless overridden, carpet floor, one desk in the north-west."""
    return Room(
        "test_render",
        2.7,
        ((0.0, 0.0), (6.0, 0.0), (6.0, 5.0), (0.0, 5.0)),
        Texture.PLAIN,
        Texture.CARPET,
        Texture.PLAIN,
        StartPose((1.0, 1.0), 0.0),
        walls=walls,
        obstacles=(DESK,),
    )


def pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return camera_pose_world(np.array([x, y, z]), 0.0, 0.0, yaw)


def fast_corners(img: np.ndarray) -> int:
    und = cv2.undistort(img, CAM.K, CAM.dist)
    return len(FAST.detect(cv2.cvtColor(und, cv2.COLOR_RGB2GRAY)))


@pytest.fixture(scope="module")
def textured() -> MujocoRenderer:
    """South wall poster, the rest plain; real textures at the default 160 texels/m."""
    scene = RoomScene(room((WallOverride(0, Texture.POSTER),)), texels_per_m=160.0)
    with MujocoRenderer(scene, CAM, seed=7) as r:
        yield r


def solid_textures(colours: dict[Texture, tuple[int, int, int]]):
    """A stand-in for ``generate_texture``: one uniform colour per kind, except POSTER which is
    top half red / bottom half blue with the left 45 % green (orientation marker)."""

    def fake(kind, width_m, height_m, seed, texels_per_m=160.0):
        h, w = max(1, round(height_m * texels_per_m)), max(1, round(width_m * texels_per_m))
        img = np.empty((h, w, 3), np.uint8)
        if kind is Texture.POSTER:
            img[: h // 2], img[h // 2 :] = (255, 0, 0), (0, 0, 255)
            img[:, : int(0.45 * w)] = (0, 255, 0)
        else:
            img[:] = colours[kind]
        return img

    return fake


@pytest.fixture(scope="module")
def synthetic() -> MujocoRenderer:
    """Walls white (south wall: orientation marker), floor yellow, desk black, no noise."""
    fake = solid_textures(
        {
            Texture.PLAIN: (255, 255, 255),
            Texture.CARPET: (255, 255, 0),
            Texture.WOOD: (0, 0, 0),
        }
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scene_mod, "generate_texture", fake)
        scene = RoomScene(room((WallOverride(0, Texture.POSTER),)), texels_per_m=40.0)
    with MujocoRenderer(scene, CAM, noise_std=0.0) as r:
        yield r


# --- features ---------------------------------------------------------------------------------


def test_textured_wall_at_2m_has_many_fast_corners(textured: MujocoRenderer) -> None:
    img = textured.render(pose(3.0, 2.0, 1.35, -math.pi / 2))  # facing the south poster wall
    n = fast_corners(img)
    assert n >= 300, n


def test_plain_wall_at_2m_has_almost_no_fast_corners(textured: MujocoRenderer) -> None:
    img = textured.render(pose(4.0, 2.5, 1.35, 0.0))  # facing the plain east wall
    n = fast_corners(img)
    assert n < 15, n


def test_image_format_and_determinism(textured: MujocoRenderer) -> None:
    T = pose(2.0, 2.5, 1.2, 0.7)
    a = textured.render(T)
    assert a.shape == (360, 640, 3) and a.dtype == np.uint8
    scene = textured.scene
    with (
        MujocoRenderer(scene, CAM, seed=7) as same,
        MujocoRenderer(scene, CAM, seed=7) as twin,
        MujocoRenderer(scene, CAM, seed=8) as other,
    ):
        first = same.render(T)
        assert np.array_equal(first, twin.render(T))
        assert not np.array_equal(same.render(T), first)  # fresh noise every frame
        diff = other.render(T).astype(int) - first.astype(int)
    # only the noise differs: std 2 levels per channel, so sqrt(2) * 2 for a difference
    assert np.std(diff) == pytest.approx(2.0 * math.sqrt(2), rel=0.15)
    assert abs(np.mean(diff)) < 0.05


def test_noiseless_render_is_the_remapped_pinhole(synthetic: MujocoRenderer) -> None:
    T = pose(3.0, 4.0, 1.35, -math.pi / 2)
    pin = synthetic.render_pinhole(T)
    assert pin.shape == (synthetic.pinhole.height, synthetic.pinhole.width, 3)
    m1, m2 = distortion_map(CAM, synthetic.pinhole, flip_rows=False)
    expected = cv2.remap(pin, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert np.array_equal(synthetic.render(T), expected)


def test_fine_texture_far_away_is_filtered_not_aliased() -> None:
    """A 1-texel checkerboard (160 texels/m): resolved when magnified at 1 m, averaged to grey
    at 4.7 m (1.9 texels per pixel, above Nyquist). Without mipmapped filtering it would alias
    into a high-contrast moire there."""

    def checker(kind, width_m, height_m, seed, texels_per_m=160.0):
        h, w = max(1, round(height_m * texels_per_m)), max(1, round(width_m * texels_per_m))
        if kind is not Texture.POSTER:
            return np.full((h, w, 3), 128, np.uint8)
        yy, xx = np.mgrid[0:h, 0:w]
        return np.repeat((((xx + yy) % 2) * 255).astype(np.uint8)[:, :, None], 3, axis=2)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scene_mod, "generate_texture", checker)
        scene = RoomScene(room((WallOverride(0, Texture.POSTER),)), texels_per_m=160.0)
    with MujocoRenderer(scene, CAM, noise_std=0.0) as r:

        def wall_std(dist_m: float) -> float:
            img = r.render(pose(3.0, dist_m, 1.35, -math.pi / 2))
            return float(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)[120:240, 220:420].std())

        near, far = wall_std(1.0), wall_std(4.7)
    assert near > 12.0  # measured ~20
    assert far < 8.0  # measured ~3.7; bilinear without mipmaps gives ~28 (simulated)


# --- orientation and geometry -----------------------------------------------------------------


def test_orientation_upright_and_not_mirrored(synthetic: MujocoRenderer) -> None:
    """4 m in front of the south wall: ceiling at the top, floor (yellow) at the bottom, the
    wall's top half red above its bottom half blue, its left part (east, u < 45 %) green."""
    img = synthetic.render(pose(3.0, 4.0, 1.35, -math.pi / 2)).astype(int)

    def colour(row: int, col: int) -> str:
        r, g, b = img[row, col]
        if r > 100 and g > 100 and b < 60:
            return "yellow"
        if r > 100 and g > 100 and b > 100:
            return "white"
        return "rgb"[int(np.argmax([r, g, b]))]

    assert colour(350, 400) == "yellow"  # floor at the bottom
    assert colour(5, 400) == "white"  # plain ceiling at the top
    assert colour(150, 500) == "r" and colour(215, 500) == "b"
    assert colour(150, 100) == "g" and colour(215, 100) == "g"


def edge_crossing(profile: np.ndarray, start: int) -> float:
    """Sub-pixel index where ``profile`` first crosses half-way from bright to dark."""
    prof = profile.astype(float)
    level = 0.5 * (prof[:3].mean() + prof[-3:].mean())
    k = int(np.argmax(prof < level))
    return start + k - 1 + (prof[k - 1] - level) / (prof[k - 1] - prof[k])


def measure_edge(gray: np.ndarray, px: np.ndarray, along_cols: bool, halfwin: int = 6):
    """For a projected edge ``px`` (N, 2): per image column (``along_cols``: a top edge, bright
    above) or per row (a left edge, bright on the left) the predicted and found crossing."""
    a, b = (0, 1) if along_cols else (1, 0)
    limit = gray.shape[1] if along_cols else gray.shape[0]
    idx = np.arange(int(np.ceil(px[:, a].min())) + 3, int(np.floor(px[:, a].max())) - 3)
    idx = idx[(idx > halfwin) & (idx < limit - halfwin)]
    order = np.argsort(px[:, a])
    pred = np.interp(idx, px[order, a], px[order, b])
    found = []
    for i, p in zip(idx, pred, strict=True):
        s0 = round(p) - halfwin
        prof = (
            gray[s0 : s0 + 2 * halfwin + 1, i] if along_cols else gray[i, s0 : s0 + 2 * halfwin + 1]
        )
        found.append(edge_crossing(prof, s0))
    return idx, pred, np.asarray(found)


@pytest.mark.parametrize("yaw_offset", [0.0, 0.5, -0.45])
def test_box_edges_and_corner_appear_where_the_camera_model_projects_them(
    synthetic: MujocoRenderer, yaw_offset: float
) -> None:
    """A black desk seen from just below its top against white walls and a yellow floor. Its
    top edges and its left vertical edge are located to sub-pixel and compared with
    ``CameraModel.project`` (lens distortion included); the top-left corner (0.9, 3.5, 0.75)
    is the intersection of local line fits to the top and the vertical edge."""
    eye = np.array([3.5, 1.5, 0.6])
    corner = np.array([0.9, 3.5, 0.75])
    yaw = math.atan2(corner[1] - eye[1], corner[0] - eye[0]) + yaw_offset
    T = pose(*eye, yaw)
    gray = cv2.cvtColor(synthetic.render(T), cv2.COLOR_RGB2GRAY)
    T_cam_world = invert_T(T)
    s = np.linspace(0.0, 1.0, 400)[:, None]

    def edge(p0, p1):
        return CAM.project(transform_points(T_cam_world, p0 + s * (np.asarray(p1) - p0)))

    c_px = CAM.project(transform_points(T_cam_world, corner[None]))[0]
    top_idx, top_pred, top_found = measure_edge(gray, edge(corner, [2.1, 3.5, 0.75]), True)
    _, side_pred, side_found = measure_edge(
        gray, edge(np.array([2.1, 3.5, 0.75]), [2.1, 4.1, 0.75]), True
    )
    left_idx, left_pred, left_found = measure_edge(gray, edge(corner, [0.9, 3.5, 0.0]), False)
    assert len(top_found) > 20 and len(left_found) > 20  # the side edge may be out of view
    for pred, found in ((top_pred, top_found), (side_pred, side_found), (left_pred, left_found)):
        assert len(found) == 0 or np.abs(found - pred).max() < 1.5
    near_top = np.abs(top_idx - c_px[0]) < 40
    near_left = np.abs(left_idx - c_px[1]) < 40
    a1, b1 = np.polyfit(top_idx[near_top], top_found[near_top], 1)  # row = a1 col + b1
    a2, b2 = np.polyfit(left_idx[near_left], left_found[near_left], 1)  # col = a2 row + b2
    row = (a1 * b2 + b1) / (1 - a1 * a2)
    found_corner = np.array([a2 * row + b2, row])
    assert np.linalg.norm(found_corner - c_px) < 1.5


def test_mujoco_camera_axes() -> None:
    R = camera_pose_world(np.zeros(3), 0.0, 0.0, 0.3)[:3, :3]
    M = mujoco_camera_matrix(R)
    assert M[:, 2] == pytest.approx(-R[:, 2])  # MuJoCo looks along -z
    assert M[:, 1] == pytest.approx([0, 0, 1], abs=1e-12)  # +y up for a level camera
    assert np.linalg.det(M) == pytest.approx(1.0)


def test_covering_pinhole_contains_every_ray() -> None:
    for cam in (CAM, CameraModel(320, 240, 300.0, 310.0, 150.0, 125.0, -0.25, 0.08, 0.0, 0.0)):
        p = covering_pinhole(cam)
        xy = cam.undistort_points(border_pixels(cam.width, cam.height))
        col = p.width / 2 - 0.5 + p.f * xy[:, 0]
        row = p.height / 2 - 0.5 + p.f * xy[:, 1]
        assert col.min() >= 1 and col.max() <= p.width - 2
        assert row.min() >= 1 and row.max() <= p.height - 2
        assert p.f == max(cam.fx, cam.fy)


# --- exposure, noise, errors ----------------------------------------------------------------


def test_auto_exposure_is_a_first_order_lag_in_log_gain() -> None:
    cfg = ExposureConfig(target_mean=120.0, time_constant_s=0.3, frame_period_s=1 / 30)
    ae = AutoExposure(cfg)
    alpha = 1 - math.exp(-(1 / 30) / 0.3)
    scene_level = 60.0  # brightness at gain 1: the ideal gain is 2
    for k in range(1, 40):
        ae.step(scene_level * ae.gain)
        expected = math.exp(math.log(2.0) * (1 - (1 - alpha) ** k))
        assert ae.gain == pytest.approx(expected, rel=1e-12)
    ae = AutoExposure(ExposureConfig(max_gain=1.5))
    for _ in range(200):
        ae.step(10.0 * ae.gain)
    assert ae.gain == 1.5


def test_auto_exposure_brightens_a_dark_view(textured: MujocoRenderer) -> None:
    T = pose(3.0, 2.0, 1.35, -math.pi / 2)
    base = textured.render(T).mean()
    with MujocoRenderer(
        textured.scene, CAM, auto_exposure=True, exposure=ExposureConfig(target_mean=base + 40)
    ) as r:
        means = [r.render(T).mean() for _ in range(30)]
    assert means[0] == pytest.approx(base, abs=1.0)
    assert np.all(np.diff(means) > -0.5)
    assert means[-1] > base + 25


def test_pixel_noise_distribution_and_determinism() -> None:
    img = np.full((200, 300, 3), 128, np.uint8)
    a = PixelNoise(2.0, seed=3).apply(img.copy()).astype(float) - 128
    b = PixelNoise(2.0, seed=3).apply(img.copy()).astype(float) - 128
    assert np.array_equal(a, b)
    assert a.std() == pytest.approx(2.0, rel=0.05) and abs(a.mean()) < 0.03
    sat = PixelNoise(2.0, seed=3).apply(np.full((10, 10, 3), 255, np.uint8))
    assert sat.max() == 255 and sat.dtype == np.uint8  # saturates, never wraps
    assert np.array_equal(PixelNoise(0.0, 1).apply(img.copy()), img)
    with pytest.raises(ConfigError):
        PixelNoise(-1.0, 0)


def test_bad_pose_and_closed_renderer(synthetic: MujocoRenderer) -> None:
    with pytest.raises(MonoexploreError, match="4x4"):
        synthetic.render(np.eye(3))
    with pytest.raises(MonoexploreError, match="rotation"):
        synthetic.render(np.diag([1.0, 1.0, -1.0, 1.0]))
    r = MujocoRenderer(synthetic.scene, CAM)
    r.close()
    r.close()
    with pytest.raises(MonoexploreError, match="closed"):
        r.render(np.eye(4))


def test_missing_egl_gives_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args, **kwargs):
        raise OSError("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(render_mod.mujoco, "GLContext", broken)
    with pytest.raises(RenderBackendError, match="libegl1 libgl1-mesa-dri libopengl0"):
        render_mod._gl_context(64, 64)


# --- built-in room, bench -------------------------------------------------------------------


def test_bench_and_render_view_on_airlab(tmp_path) -> None:
    out = tmp_path / "bench.json"
    res = bench_render("airlab", 8, str(out), seed=1)
    assert out.exists()
    assert set(res) == {
        "room",
        "frames",
        "width",
        "height",
        "render_ms_p50",
        "render_ms_p95",
        "render_ms_mean",
        "scene_build_ms",
        "backend",
        "mujoco_version",
    }
    assert (res["room"], res["frames"], res["width"], res["height"]) == ("airlab", 8, 640, 360)
    assert 0 < res["render_ms_p50"] <= res["render_ms_p95"]
    assert res["scene_build_ms"] > 0
    png = tmp_path / "view.png"
    img = render_view("airlab", 2.0, 3.0, 1.2, 0.0, str(png))
    assert cv2.imread(str(png)).shape == (360, 640, 3)
    assert fast_corners(img) >= 300  # a furnished, postered room is feature-rich
