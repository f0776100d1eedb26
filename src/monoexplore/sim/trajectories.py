"""Scripted reference trajectories generated from a room's floor plan (for dataset recording).

Every trajectory starts hovering above the take-off point (after ``takeoff()``) and is a smooth
function of time ``t_s -> (x, y, z, yaw)`` in the world frame, sampled densely and interpolated.

* ``survey``: a loop through the free space, kept about ``clearance_m`` (1.5 m) from walls and
  obstacles: the boundary of the free space eroded by that clearance, smoothed. The camera looks
  outward, at the walls, so the drone translates sideways to its view (good parallax) and the yaw
  changes gently as the loop turns. Height oscillates between 1.0 and 1.5 m.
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

from monoexplore.world.floorplan import rasterize_room
from monoexplore.world.room import Room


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
    loop_yaw = _outward_yaw(loop, cfg.yaw_smoothing_m / max(length / len(loop), 1e-6))
    start = np.array([*room.start.position])
    yaw0 = room.start.yaw
    yaw1 = yaw0 + _wrap(loop_yaw[0] - yaw0)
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
    closed_yaw = np.append(loop_yaw, loop_yaw[-1] + _wrap(loop_yaw[0] - loop_yaw[-1]))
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


def _wrap(a: float) -> float:
    return math.pi - ((math.pi - a) % (2 * math.pi))
