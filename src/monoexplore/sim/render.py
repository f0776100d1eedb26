"""Camera images of a :class:`~monoexplore.sim.scene.RoomScene`, distorted like the real lens.

Pipeline per frame (:meth:`MujocoRenderer.render`):

1. MuJoCo renders an undistorted *pinhole* image (EGL, offscreen, MSAA off, no shadows, MuJoCo's
   trilinear-mipmapped texture filtering) whose principal point is centred and whose field of
   view covers the undistorted extent of the whole distorted image (:func:`covering_pinhole`);
2. ``cv2.remap`` with a map built once (:func:`distortion_map`): each output pixel is undistorted
   with :meth:`CameraModel.undistort_points` (thesis eqs. 3.1-3.3 inverted) and looked up in the
   pinhole image; the map also undoes OpenGL's bottom-up row order;
3. optional auto-exposure (:class:`AutoExposure`, a gain with a first-order lag, like the
   AR.Drone 2.0 camera's automatic exposure, thesis §4.1.1 and the outdoor test of Fig. 5.17);
4. additive, seeded, per-pixel Gaussian noise (:class:`PixelNoise`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtri

from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.camera import CameraModel
from monoexplore.sim.mujoco_gl import mujoco
from monoexplore.sim.scene import COLLISION_GROUP, HULL_GROUP, RoomScene

EGL_PACKAGES = "libegl1 libgl1-mesa-dri libopengl0"


class RenderBackendError(MonoexploreError):
    """No usable offscreen OpenGL (EGL) context."""


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Square-pixel pinhole with a centred principal point: pixel centre (col, row) of the
    normalised point (x, y) is ``(width / 2 - 0.5 + f x, height / 2 - 0.5 + f y)``."""

    width: int
    height: int
    f: float

    @property
    def fovy_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.f)))


def border_pixels(width: int, height: int) -> np.ndarray:
    """Centres of all pixels on the image border, (N, 2) as (col, row)."""
    u, v = np.arange(width, dtype=float), np.arange(height, dtype=float)
    return np.vstack(
        [
            np.column_stack([u, np.zeros_like(u)]),
            np.column_stack([u, np.full_like(u, height - 1)]),
            np.column_stack([np.zeros_like(v), v]),
            np.column_stack([np.full_like(v, width - 1), v]),
        ]
    )


def covering_pinhole(
    camera: CameraModel, oversample: float = 1.0, margin_px: int = 2
) -> PinholeIntrinsics:
    """The pinhole render whose image contains the undistorted rays of every pixel of the
    distorted image, with focal length ``oversample * max(fx, fy)`` (the distorted image's
    sampling density at its centre)."""
    xy = camera.undistort_points(border_pixels(camera.width, camera.height))
    half_x, half_y = np.abs(xy[:, 0]).max(), np.abs(xy[:, 1]).max()
    f = oversample * max(camera.fx, camera.fy)
    w = 2 * math.ceil(f * half_x + 0.5 + margin_px)
    h = 2 * math.ceil(f * half_y + 0.5 + margin_px)
    return PinholeIntrinsics(int(w), int(h), float(f))


def distortion_map(camera: CameraModel, pinhole: PinholeIntrinsics, flip_rows: bool = True):
    """Fixed-point ``cv2.remap`` maps from the pinhole render to the distorted image.

    For output pixel (u, v): ``(x, y) = undistort(u, v)``; the source is the pinhole pixel
    ``(W/2 - 0.5 + f x, H/2 - 0.5 + f y)``, row mirrored if the render is bottom-up (OpenGL).
    """
    uu, vv = np.meshgrid(
        np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float)
    )
    xy = camera.undistort_points(np.column_stack([uu.ravel(), vv.ravel()]))
    col = pinhole.width / 2 - 0.5 + pinhole.f * xy[:, 0]
    row = pinhole.height / 2 - 0.5 + pinhole.f * xy[:, 1]
    if flip_rows:
        row = (pinhole.height - 1) - row
    shape = (camera.height, camera.width)
    map_x = col.reshape(shape).astype(np.float32)
    map_y = row.reshape(shape).astype(np.float32)
    return cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)


def mujoco_camera_matrix(R_world_cam: np.ndarray) -> np.ndarray:
    """MuJoCo camera axes (x right, y up, looking along -z) from the optical-frame rotation
    (x right, y down, z forward): columns ``[x, -y, -z]``."""
    return R_world_cam @ np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class ExposureConfig:
    """Automatic exposure: mean brightness driven to ``target_mean`` (0-255) in log-gain with a
    first-order lag of ``time_constant_s`` at ``frame_period_s`` per frame (30 Hz)."""

    target_mean: float = 118.0
    time_constant_s: float = 0.3
    frame_period_s: float = 1.0 / 30.0
    min_gain: float = 0.25
    max_gain: float = 4.0

    def __post_init__(self) -> None:
        if not 0 < self.target_mean < 255:
            raise ConfigError(f"exposure.target_mean must be in (0, 255), got {self.target_mean}")
        if self.time_constant_s < 0 or self.frame_period_s <= 0:
            raise ConfigError("exposure time constant must be >= 0 and frame period > 0")
        if not 0 < self.min_gain <= 1.0 <= self.max_gain:
            raise ConfigError("exposure gains need 0 < min_gain <= 1 <= max_gain")


class AutoExposure:
    """``log g <- log g + a (log g* - log g)``, ``g* = g target / mean`` the gain that would
    have hit the target, ``a = 1 - exp(-T / tau)``; ``g`` clipped to [min_gain, max_gain]."""

    def __init__(self, config: ExposureConfig | None = None) -> None:
        self.config = config or ExposureConfig()
        tau = self.config.time_constant_s
        self._alpha = 1.0 if tau == 0 else 1.0 - math.exp(-self.config.frame_period_s / tau)
        self.gain = 1.0

    def step(self, mean_brightness: float) -> float:
        """Update from the mean brightness (0-255) of the frame just exposed with ``gain``;
        returns the gain for the next frame."""
        cfg = self.config
        target_gain = self.gain * cfg.target_mean / max(mean_brightness, 1.0)
        log_g = math.log(self.gain) + self._alpha * (math.log(target_gain) - math.log(self.gain))
        self.gain = min(cfg.max_gain, max(cfg.min_gain, math.exp(log_g)))
        return self.gain


class PixelNoise:
    """Seeded additive per-pixel, per-channel noise, N(0, std^2) rounded to integer levels.

    Fast sampling by inverse CDF on uniform bytes (``Generator.bytes``): byte ``i`` maps to
    ``round(std * Phi^-1((i + 0.5) / 256))``, split into a positive and a negative uint8 part
    for OpenCV's saturating add/subtract. Exact to 1/256 in probability; tails beyond 2.9 std
    are cut (probability < 0.4 %).
    """

    def __init__(self, std: float, seed: int) -> None:
        if not (math.isfinite(std) and std >= 0):
            raise ConfigError(f"noise_std must be a finite number >= 0, got {std}")
        self.std = float(std)
        self._rng = np.random.default_rng(seed)
        levels = np.rint(self.std * ndtri((np.arange(256) + 0.5) / 256.0))
        self._lut_pos = np.clip(levels, 0, 255).astype(np.uint8)
        self._lut_neg = np.clip(-levels, 0, 255).astype(np.uint8)

    def apply(self, img: np.ndarray) -> np.ndarray:
        """Add noise to ``img`` (uint8) in place and return it."""
        if self.std == 0:
            return img
        u = np.frombuffer(self._rng.bytes(img.size), dtype=np.uint8).reshape(img.shape)
        cv2.add(img, cv2.LUT(u, self._lut_pos), dst=img)
        cv2.subtract(img, cv2.LUT(u, self._lut_neg), dst=img)
        return img


def _gl_context(width: int, height: int):
    try:
        gl = mujoco.GLContext(width, height)
        gl.make_current()
    except Exception as exc:  # any backend failure: missing libraries, no device, bad env
        raise RenderBackendError(
            f"cannot create an offscreen OpenGL context (MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL')!r}): {exc}. Rendering needs EGL: "
            f"install the Debian packages {EGL_PACKAGES} and set MUJOCO_GL=egl before mujoco "
            f"is first imported"
        ) from exc
    return gl


class MujocoRenderer:
    """Renders distorted RGB frames of ``scene`` for ``camera`` (implements ``Renderer``).

    Owns an EGL context, made current on every call, so renderers can be used from any single
    thread at a time. Call :meth:`close` (or use ``with``) to free it.
    """

    def __init__(
        self,
        scene: RoomScene,
        camera: CameraModel,
        noise_std: float = 2.0,
        auto_exposure: bool = False,
        seed: int = 0,
        *,
        oversample: float = 1.0,
        exposure: ExposureConfig | None = None,
    ) -> None:
        if not (math.isfinite(oversample) and 0.25 <= oversample <= 4.0):
            raise ConfigError(f"oversample must be in [0.25, 4], got {oversample}")
        self.scene, self.camera = scene, camera
        self.pinhole = covering_pinhole(camera, oversample)
        self._map1, self._map2 = distortion_map(camera, self.pinhole)
        self.noise = PixelNoise(noise_std, seed)
        self.exposure = AutoExposure(exposure) if auto_exposure else None
        self._init_mujoco()

    def _init_mujoco(self) -> None:
        m, p = self.scene.model, self.pinhole
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), p.width)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), p.height)
        self._gl = _gl_context(p.width, p.height)
        self._con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._data = mujoco.MjData(m)
        mujoco.mj_forward(m, self._data)
        self._scn = mujoco.MjvScene(m, maxgeom=m.ngeom + 16)
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG", "mjRND_HAZE"):
            self._scn.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[COLLISION_GROUP] = 0
        self._opt.geomgroup[HULL_GROUP] = 0
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.scene.camera_id
        self._rect = mujoco.MjrRect(0, 0, p.width, p.height)
        self._buf = np.empty((p.height, p.width, 3), dtype=np.uint8)

    def _render_raw(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The bottom-up pinhole render (OpenGL row order) into the internal buffer."""
        if self._con is None:
            raise MonoexploreError("renderer is closed")
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise MonoexploreError(f"T_world_cam must be a finite 4x4 matrix, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise MonoexploreError("T_world_cam: the upper-left 3x3 block is not a rotation")
        m, d, cid = self.scene.model, self._data, self.scene.camera_id
        m.cam_fovy[cid] = self.pinhole.fovy_deg
        d.cam_xpos[cid] = T[:3, 3]
        d.cam_xmat[cid] = mujoco_camera_matrix(T[:3, :3]).ravel()
        self._gl.make_current()
        mujoco.mjv_updateScene(
            m, d, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scn
        )
        mujoco.mjr_render(self._rect, self._scn, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf

    def render_pinhole(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Undistorted pinhole image (top-down rows, :attr:`pinhole` intrinsics), no noise."""
        return np.flipud(self._render_raw(T_world_cam)).copy()

    def render(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Distorted RGB uint8 (h, w, 3) frame seen from ``T_world_cam`` (optical frame)."""
        raw = self._render_raw(T_world_cam)
        img = cv2.remap(
            raw, self._map1, self._map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        if self.exposure is not None:
            gain = self.exposure.gain
            if gain != 1.0:
                img = cv2.convertScaleAbs(img, alpha=gain)
            self.exposure.step(sum(cv2.mean(img)[:3]) / 3.0)
        return self.noise.apply(img)

    def close(self) -> None:
        """Free the OpenGL resources (idempotent)."""
        if getattr(self, "_con", None) is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> MujocoRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # no module globals here (``contextlib`` may already be gone at interpreter shutdown,
        # which printed "Exception ignored in MujocoRenderer.__del__" after every render)
        try:  # noqa: SIM105 -- shutdown: nothing left to free or report
            self.close()
        except Exception:
            pass
