"""Scripted reference trajectories generated from a room's floor plan (for dataset recording).

Every trajectory starts hovering above the take-off point (after ``takeoff()``) and is a smooth
function of time ``t_s -> (x, y, z, yaw)`` in the world frame, sampled densely and interpolated.

* ``survey``: a loop through the free space, kept about ``clearance_m`` (1.5 m) from walls and
  obstacles: the boundary of the free space eroded by that clearance, smoothed. The camera looks
  outward, at the walls, so the drone translates sideways to its view (good parallax) and the yaw
  changes gently as the loop turns. Height oscillates between 1.0 and 1.5 m. A survey pilot
  keeps something to track in view: where the outward view would show less than
  ``min_textured_view`` (half the image) of textured surface -- a plain wall filling the
  image -- the yaw along the loop is planned instead (:func:`textured_yaw_path`, dynamic
  programming over yaw: no texture deficit where avoidable, the least turning away from the
  outward view, smooth). The room's textures are known here (the simulator's side), never to
  the SLAM. Rooms whose outward view is textured all round (airlab, corridor) keep the
  outward yaw unchanged. Every lap flies the same yaw, so the end of a lap re-observes its
  start. The plain-wall stare stays in the ``rotation`` trajectory.
* ``rotation``: a short sideways translation (so monocular SLAM can initialise), then a yaw-only
  spin in place: the hard case for monocular SLAM (thesis Fig. 3.13).
* ``init``: the take-off and climb of tum_ardrone's autoInit: hover, climb ~0.8 m, hold, descend.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from monoexplore.geometry.transforms import wrap_angle
from monoexplore.world.floorplan import rasterize_room
from monoexplore.world.room import CylinderObstacle, Room


class TrajectoryName(enum.StrEnum):
    SURVEY = "survey"
    ROTATION = "rotation"
    INIT = "init"


@dataclass(frozen=True)
class TrajectoryConfig:
    clearance_m: float = 1.5
    min_clearance_m: float = 0.7  # narrow rooms: never closer than this
    min_loop_m: float = 10.0  # shrink the clearance until the loop is at least this long
    resolution_m: float = 0.05
    speed_max_mps: float = 0.45
    z_low_m: float = 1.0
    z_high_m: float = 1.5
    z_period_s: float = 20.0
    yaw_smoothing_m: float = 0.8
    transit_speed_mps: float = 0.3
    spin_rate_radps: float = 0.5
    transit_yaw_radps: float = 0.3
    hover_height_m: float = 1.0
    min_textured_view: float = 0.5  # fraction of the image that must show a textured surface
    max_view_offset_deg: float = 180.0  # the most the yaw may turn away from the outward view
    view_hfov_deg: float = 77.0  # the SLAM's undistorted pinhole view of the front camera
    view_vfov_deg: float = 51.4
    view_sample_m: float = 0.1  # loop spacing at which the view is evaluated


@dataclass(frozen=True)
class Trajectory:
    """A densely sampled reference; ``yaw`` is unwrapped (continuous)."""

    name: str
    t_s: np.ndarray
    xyz: np.ndarray
    yaw: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def __call__(self, t: float) -> tuple[float, float, float, float]:
        t = min(max(t, 0.0), self.duration_s)
        x, y, z = (float(np.interp(t, self.t_s, self.xyz[:, k])) for k in range(3))
        return x, y, z, float(np.interp(t, self.t_s, self.yaw))

    def velocity(self, t: float, dt: float = 0.02) -> tuple[float, float, float, float]:
        """Central-difference derivative (feed-forward for the privileged follower)."""
        a, b = self(t - dt), self(t + dt)
        return tuple((bb - aa) / (2 * dt) for aa, bb in zip(a, b, strict=True))  # type: ignore[return-value]

    def path_length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.xyz, axis=0), axis=1).sum())


def make_trajectory(
    name: str | TrajectoryName, room: Room, seconds: float, config: TrajectoryConfig | None = None
) -> Trajectory:
    cfg = config or TrajectoryConfig()
    kind = TrajectoryName(name)
    if seconds <= 0:
        raise ValueError("trajectory duration must be positive")
    if kind is TrajectoryName.SURVEY:
        return survey(room, seconds, cfg)
    if kind is TrajectoryName.ROTATION:
        return rotation(room, seconds, cfg)
    return init_climb(room, seconds, cfg)


# --- survey ------------------------------------------------------------------------------------


def clearance_map(room: Room, resolution_m: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Distance (m) from each free cell to the nearest wall/obstacle, plus cell centres."""
    plan = rasterize_room(room, resolution_m)
    free = plan.inside & ~plan.occupied
    dist = ndimage.distance_transform_edt(free) * resolution_m
    return dist, plan.cell_centers(), resolution_m


def survey_loop(room: Room, cfg: TrajectoryConfig) -> np.ndarray:
    """Closed loop (N, 2) at ``clearance_m`` from everything -- or, where the room is too
    small for a loop of ``min_loop_m`` at that distance, at the largest clearance that allows
    one (never below ``min_clearance_m``). Counter-clockwise, starting at the loop point
    nearest the take-off position."""
    dist, centers, res = clearance_map(room, cfg.resolution_m)
    contour = None
    for c in np.arange(cfg.clearance_m, cfg.min_clearance_m - 1e-9, -0.1):
        contour = _largest_contour(dist >= c)
        if contour is not None and _perimeter(centers, contour) >= cfg.min_loop_m:
            break
    if contour is None:
        raise ValueError(f"room '{room.name}' has no space {cfg.min_clearance_m} m from walls")
    pts = centers[contour[:, 1], contour[:, 0]]
    pts = _smooth_closed(pts, sigma_pts=max(2, int(0.4 / res)))
    if _signed_area(pts) < 0:
        pts = pts[::-1]
    start = np.asarray(room.start.position)
    i0 = int(np.argmin(np.linalg.norm(pts - start, axis=1)))
    return np.roll(pts, -i0, axis=0)


def _largest_contour(mask: np.ndarray) -> np.ndarray | None:
    contours, _ = cv2.findContours(
        mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    if not contours:
        return None
    return max(contours, key=cv2.contourArea).reshape(-1, 2)  # (col, row)


def _perimeter(centers: np.ndarray, contour: np.ndarray) -> float:
    pts = centers[contour[:, 1], contour[:, 0]]
    return float(_arc_length(np.vstack([pts, pts[:1]]))[-1])


def survey(room: Room, seconds: float, cfg: TrajectoryConfig) -> Trajectory:
    loop = survey_loop(room, cfg)
    arc = _arc_length(np.vstack([loop, loop[:1]]))
    length = float(arc[-1])
    sigma_pts = cfg.yaw_smoothing_m / max(length / len(loop), 1e-6)
    loop_yaw = _outward_yaw(loop, sigma_pts)
    loop_yaw = textured_view_yaw(room, loop, loop_yaw, cfg)
    start = np.array([*room.start.position])
    yaw0 = room.start.yaw
    yaw1 = yaw0 + wrap_angle(loop_yaw[0] - yaw0)
    transit = float(np.linalg.norm(loop[0] - start))
    t_transit = max(
        transit / cfg.transit_speed_mps + 2.0, abs(yaw1 - yaw0) / cfg.transit_yaw_radps + 1.0
    )
    speed = min(cfg.speed_max_mps, length / max(seconds - t_transit, 1.0))
    t = np.arange(0.0, seconds + 1e-9, 0.02)
    xy = np.empty((len(t), 2))
    yaw = np.empty(len(t))
    # Transit: minimum-jerk from the take-off point to the loop, turning to the loop's yaw.
    on = t < t_transit
    s = _min_jerk(np.clip(t / t_transit, 0, 1))
    xy[on] = start + s[on, None] * (loop[0] - start)
    yaw[on] = yaw0 + s[on] * (yaw1 - yaw0)
    # Loop at constant speed, as many laps as the time allows.
    laps, frac = np.divmod((t[~on] - t_transit) * speed, length)
    closed_xy = np.vstack([loop, loop[:1]])
    closed_yaw = np.append(loop_yaw, loop_yaw[-1] + wrap_angle(loop_yaw[0] - loop_yaw[-1]))
    xy[~on, 0] = np.interp(frac, arc, closed_xy[:, 0])
    xy[~on, 1] = np.interp(frac, arc, closed_xy[:, 1])
    lap_turn = closed_yaw[-1] - closed_yaw[0]
    yaw[~on] = np.interp(frac, arc, closed_yaw) + laps * lap_turn + (yaw1 - loop_yaw[0])
    z = _height_profile(t, cfg)
    return Trajectory("survey", t, np.column_stack([xy, z]), yaw)


# --- rotation and init -------------------------------------------------------------------------


def rotation(room: Room, seconds: float, cfg: TrajectoryConfig) -> Trajectory:
    """Sideways 0.6 m and back (initialisation baseline), then spin in place."""
    t = np.arange(0.0, seconds + 1e-9, 0.02)
    x0, y0 = room.start.position
    yaw0 = room.start.yaw
    left = np.array([-math.sin(yaw0), math.cos(yaw0)])
    t_init = min(8.0, 0.4 * seconds)
    phase = np.clip(t / t_init, 0, 1)
    offset = 0.6 * np.sin(math.pi * _min_jerk(phase))
    xy = np.array([x0, y0]) + offset[:, None] * left
    spin_t = np.clip(t - t_init - 1.0, 0, None)
    yaw = yaw0 + cfg.spin_rate_radps * spin_t
    z = np.full(len(t), cfg.hover_height_m + 0.2)
    return Trajectory("rotation", t, np.column_stack([xy, z]), yaw)


def init_climb(room: Room, seconds: float, cfg: TrajectoryConfig) -> Trajectory:
    """tum_ardrone autoInit-like: hover 2 s, climb 0.8 m in 4 s, hold 2 s, descend 4 s."""
    t = np.arange(0.0, seconds + 1e-9, 0.02)
    x0, y0 = room.start.position
    up = _min_jerk(np.clip((t - 2.0) / 4.0, 0, 1))
    down = _min_jerk(np.clip((t - 8.0) / 4.0, 0, 1))
    z = cfg.hover_height_m + 0.8 * (up - down)
    xy = np.tile([x0, y0], (len(t), 1))
    return Trajectory("init", t, np.column_stack([xy, z]), np.full(len(t), room.start.yaw))


# --- what the camera sees: a 2.5-D panorama of textured surface --------------------------------


@dataclass(frozen=True)
class Surfaces:
    """Vertical faces of the room as 2-D segments: walls (to the ceiling) and obstacle sides."""

    a: np.ndarray  # (S, 2) segment starts
    b: np.ndarray  # (S, 2) segment ends
    top_m: np.ndarray  # (S,) height of the face's top edge
    textured: np.ndarray  # (S,) bool
    is_wall: np.ndarray  # (S,) bool


def room_surfaces(room: Room, cylinder_sides: int = 16) -> Surfaces:
    faces: list[tuple[np.ndarray, float, bool, bool]] = []
    for i in range(room.n_edges):
        faces.append((np.array(room.edge(i)), room.ceiling, room.edge_texture(i).has_features,
                      True))
    for ob in room.obstacles:
        if isinstance(ob, CylinderObstacle):
            ang = np.linspace(0, 2 * math.pi, cylinder_sides, endpoint=False)
            poly = np.asarray(ob.center) + ob.radius * np.column_stack([np.cos(ang), np.sin(ang)])
        else:
            poly = np.asarray(ob.corners())
        for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            faces.append((np.array([p, q]), ob.height, ob.texture.has_features, False))
    seg = np.array([f[0] for f in faces])
    return Surfaces(seg[:, 0], seg[:, 1], np.array([f[1] for f in faces]),
                    np.array([f[2] for f in faces]), np.array([f[3] for f in faces]))


def ray_hits(origins: np.ndarray, dirs: np.ndarray, s: Surfaces) -> np.ndarray:
    """Distance along each ray (N, R) to each face (S): (N, R, S), inf where it misses."""
    e = s.b - s.a  # (S, 2)
    w = s.a[None, :, :] - origins[:, None, :]  # (N, S, 2)
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
    den = cross(dirs[:, None, :], e[None, :, :])  # (R, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(w[:, None], e[None, None]) / den[None]  # (N, R, S)
        u = cross(w[:, None], dirs[None, :, None, :]) / den[None]
    ok = (np.abs(den) > 1e-12)[None] & (t > 1e-6) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf)


def _span(lo: np.ndarray, hi: np.ndarray, v: float) -> np.ndarray:
    """Length of the vertical-angle interval [lo, hi] inside the view [-v, v]."""
    return np.clip(np.minimum(hi, v) - np.maximum(lo, -v), 0.0, None)


def textured_panorama(room: Room, xy: np.ndarray, z: np.ndarray, vfov_rad: float,
                      n_dirs: int = 360) -> np.ndarray:
    """Fraction of each image column that shows a textured surface, (N, n_dirs), for a level
    camera at ``xy``/``z`` looking along yaw ``2 pi k / n_dirs``. Per column: the floor up to
    the first face, that face, above a low obstacle the floor behind it and the wall, then the
    ceiling (a 2.5-D model: one obstacle per column)."""
    s = room_surfaces(room)
    ang = np.arange(n_dirs) * (2 * math.pi / n_dirs)
    t = ray_hits(xy, np.column_stack([np.cos(ang), np.sin(ang)]), s)
    first = np.argmin(t, axis=2)
    r1 = np.take_along_axis(t, first[..., None], 2)[..., 0]
    wall = np.where(s.is_wall[None, None], t, np.inf)
    wi = np.argmin(wall, axis=2)
    rw = np.take_along_axis(wall, wi[..., None], 2)[..., 0]
    zc, v = z[:, None], vfov_rad / 2
    h1 = s.top_m[first]
    a_base, a_top = np.arctan2(-zc, r1), np.arctan2(h1 - zc, r1)
    a_wall_base, a_wall_top = np.arctan2(-zc, rw), np.arctan2(room.ceiling - zc, rw)
    floor = room.floor_texture.has_features
    tex = floor * _span(-v, a_base, v) + s.textured[first] * _span(a_base, a_top, v)
    behind = ~s.is_wall[first]
    tex += behind * floor * _span(a_top, a_wall_base, v)
    tex += behind * s.textured[wi] * _span(np.maximum(a_top, a_wall_base), a_wall_top, v)
    tex += room.ceiling_texture.has_features * _span(np.maximum(a_top, a_wall_top), v, v)
    return tex / (2 * v)


def view_fraction(panorama: np.ndarray, yaw: np.ndarray, hfov_rad: float) -> np.ndarray:
    """Textured fraction of the whole image at ``yaw`` (N,), columns weighted by their pixel
    width (a pinhole image has 1/cos^2 more pixels per radian at the edge)."""
    n = panorama.shape[1]
    off = np.linspace(-hfov_rad / 2, hfov_rad / 2, 41)
    w = 1.0 / np.cos(off) ** 2
    col = np.round((yaw[:, None] + off[None]) * n / (2 * math.pi)).astype(int) % n
    vals = np.take_along_axis(panorama, col, 1)
    return (vals * w).sum(1) / w.sum()


def textured_view_yaw(room: Room, loop: np.ndarray, loop_yaw: np.ndarray,
                      cfg: TrajectoryConfig) -> np.ndarray:
    """The survey's yaw (N,) at each loop point: ``loop_yaw`` (outward) if that view shows at
    least ``min_textured_view`` textured surface all round the loop; else the yaw path of
    :func:`textured_yaw_path`, smoothed (continuous; a lap may turn less than the loop)."""
    spacing = float(np.linalg.norm(np.diff(loop, axis=0), axis=1).mean())
    sub = np.arange(0, len(loop), max(1, round(cfg.view_sample_m / max(spacing, 1e-6))))
    z = np.full(len(sub), 0.5 * (cfg.z_low_m + cfg.z_high_m))
    pano = textured_panorama(room, loop[sub], z, math.radians(cfg.view_vfov_deg))
    hfov = math.radians(cfg.view_hfov_deg)
    if (view_fraction(pano, loop_yaw[sub], hfov) >= cfg.min_textured_view).all():
        return loop_yaw
    states = np.deg2rad(np.arange(0.0, 360.0, YAW_STEP_DEG))
    frac = np.stack([view_fraction(pano, np.full(len(sub), y), hfov) for y in states], axis=1)
    dev = wrap_angle(states[None, :] - loop_yaw[sub, None])
    path = textured_yaw_path(frac, dev, cfg.min_textured_view,
                             math.radians(cfg.max_view_offset_deg))
    yaw = np.unwrap(states[path])
    turn = yaw[-1] + wrap_angle(yaw[0] - yaw[-1]) - yaw[0]  # over one lap, back to the start
    trend = np.linspace(0.0, turn, len(sub), endpoint=False)
    yaw = ndimage.gaussian_filter1d(yaw - trend, 2.0, mode="wrap") + trend
    idx = np.append(sub, len(loop))
    return np.interp(np.arange(len(loop)), idx, np.append(yaw, yaw[0] + turn))


YAW_STEP_DEG = 5.0  # yaw resolution of the survey's view planning


def textured_yaw_path(frac: np.ndarray, dev: np.ndarray, f_min: float, max_dev: float,
                      max_step: int = 2) -> np.ndarray:
    """Yaw state index (N,) along a closed loop, one of K evenly spaced yaws per sample
    (``dev`` (N, K): each state's deviation from the outward yaw), by dynamic programming
    (Viterbi): minimise 100 x the textured-view deficit below ``f_min`` + (deviation / 90
    deg)^2 + 0.05 x (yaw change in states)^2, with changes of at most ``max_step`` states per
    sample and deviations of at most ``max_dev``. The loop is cut at the sample whose outward
    view is the most textured; it starts and ends there looking outward."""
    n, k = frac.shape
    out = np.argmin(np.abs(dev), axis=1)  # the outward state
    s0 = int(np.argmax(frac[np.arange(n), out]))
    order = np.roll(np.arange(n), -s0)
    node = 100.0 * np.maximum(f_min - frac[order], 0.0) + (dev[order] / (math.pi / 2)) ** 2
    node[np.abs(dev[order]) > max_dev + 1e-9] = np.inf
    d = np.abs(np.subtract.outer(np.arange(k), np.arange(k)))
    d = np.minimum(d, k - d)
    edge = np.where(d <= max_step, 0.05 * d**2, np.inf)
    start = int(out[s0])
    cost = np.full(k, np.inf)
    cost[start] = node[0, start]
    back = np.zeros((n, k), int)
    for i in range(1, n):
        total = cost[:, None] + edge
        back[i] = np.argmin(total, axis=0)
        cost = total[back[i], np.arange(k)] + node[i]
    j = int(np.argmin(cost + edge[:, start]))
    path = np.empty(n, int)
    for i in range(n - 1, -1, -1):
        path[i] = j
        j = back[i, j]
    return path[np.argsort(order)]


# --- helpers -----------------------------------------------------------------------------------


def _height_profile(t: np.ndarray, cfg: TrajectoryConfig) -> np.ndarray:
    """Starts at the take-off hover height and oscillates between z_low and z_high."""
    base = min(cfg.hover_height_m, cfg.z_low_m)
    swing = 0.5 * (1.0 - np.cos(2 * math.pi * t / cfg.z_period_s))
    return base + (cfg.z_low_m - base) + (cfg.z_high_m - cfg.z_low_m) * swing


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 10s^3 - 15s^4 + 6s^5 on [0, 1]."""
    return s**3 * (10 - 15 * s + 6 * s * s)


def _smooth_closed(pts: np.ndarray, sigma_pts: float) -> np.ndarray:
    return np.stack(
        [ndimage.gaussian_filter1d(pts[:, k], sigma_pts, mode="wrap") for k in range(2)], axis=1
    )


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _arc_length(pts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])


def _outward_yaw(loop: np.ndarray, sigma_pts: float) -> np.ndarray:
    """Yaw looking outward from the loop's centroid towards the walls, unwrapped and smoothed
    along the (closed) loop. Radial rather than the local normal: the normal flips at every
    dent of the loop, the radial direction turns at about speed / radius."""
    radial = loop - loop.mean(axis=0)
    yaw = np.unwrap(np.arctan2(radial[:, 1], radial[:, 0]))
    turns = round((yaw[-1] - yaw[0]) / (2 * math.pi))
    trend = np.linspace(0, 2 * math.pi * turns, len(yaw), endpoint=False)
    smooth = ndimage.gaussian_filter1d(yaw - trend, max(sigma_pts, 1.0), mode="wrap")
    return smooth + trend
