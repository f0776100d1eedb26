"""Identify the motion-model constants c1..c8 (and the control delay) from a recorded flight.

Each channel of :mod:`monoexplore.fusion.motion_model` is a first-order response, fitted by
output error with ``scipy.optimize.least_squares``: the log is cut into ``segment_s`` pieces,
each simulated from its measured initial value (multiple shooting, so drift cannot pile up),
and the simulated output is compared with the measured one.

* attitude (c3, c4): roll/pitch from the tilt commands; the control delay is the grid value
  that fits this channel best, and is used for all channels;
* yaw rate (c5, c6): yaw from the yaw-rate command;
* horizontal (c1, c2): map-frame velocity driven by the *measured* attitude;
* vertical (c7, c8, descent factor): vertical speed (navdata vz, or the altimeter's height).

Samples in which the AR.Drone ignores commands (not HOVERING/FLYING) or flies its own
auto-hover (an all-zero command) are left out: the model does not describe them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from monoexplore.errors import DatasetError
from monoexplore.fusion.config import MotionModelParams, VelocityFrame
from monoexplore.fusion.motion_model import tilt_force
from monoexplore.geometry.transforms import rpy_to_matrix
from monoexplore.messages import CmdVel, FlightState, Navdata

_ACTIVE = (FlightState.HOVERING, FlightState.FLYING)


@dataclass(frozen=True)
class FlightLog:
    """Navdata samples (capture times ``t_s``) and the commands sent (``cmd_t_s``, (M, 4))."""

    t_s: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    vx: np.ndarray  # navdata frame (see velocity_frame)
    vy: np.ndarray
    vz: np.ndarray  # NaN where unknown
    altitude: np.ndarray
    active: np.ndarray  # commands act (HOVERING / FLYING)
    cmd_t_s: np.ndarray
    cmd: np.ndarray
    velocity_frame: VelocityFrame = VelocityFrame.HEADING

    def commands_at(self, t_s: np.ndarray) -> np.ndarray:
        """The command that had been sent last at each time (zeros before the first)."""
        k = np.searchsorted(self.cmd_t_s, t_s, side="right") - 1
        out = np.zeros((len(t_s), 4))
        ok = k >= 0
        out[ok] = self.cmd[k[ok]]
        return np.clip(out, -1.0, 1.0)


def flight_log_from_messages(navdata: Sequence[Navdata], commands: Sequence[tuple[int, CmdVel]],
                             velocity_frame: VelocityFrame = VelocityFrame.HEADING) -> FlightLog:
    """Build a log from recorded Navdata and ``(send stamp ns, CmdVel)`` pairs."""
    if len(navdata) < 10:
        raise DatasetError(f"need at least 10 navdata samples, got {len(navdata)}")
    nav = sorted(navdata, key=lambda m: m.header.stamp_ns)
    cmds = sorted(commands, key=lambda c: c[0])
    col = lambda f: np.array([getattr(m, f) for m in nav], dtype=float)  # noqa: E731
    return FlightLog(
        t_s=np.array([m.header.stamp_ns for m in nav]) * 1e-9, roll=col("roll_rad"),
        pitch=col("pitch_rad"), yaw=np.unwrap(col("yaw_rad")), vx=col("vx_mps"),
        vy=col("vy_mps"), vz=col("vz_mps"), altitude=col("altitude_m"),
        active=np.array([m.state in _ACTIVE for m in nav]),
        cmd_t_s=np.array([c[0] for c in cmds], dtype=float) * 1e-9,
        cmd=np.array([[c[1].linear_x, c[1].linear_y, c[1].linear_z, c[1].angular_z]
                      for c in cmds], dtype=float).reshape(-1, 4),
        velocity_frame=velocity_frame)


@dataclass(frozen=True)
class IdentificationResult:
    params: MotionModelParams
    control_delay_ms: float
    rms: dict[str, float]  # residual RMS per channel (rad, rad, m/s, m/s)
    segments: int


def _segments(n: int, length: int, valid: np.ndarray) -> np.ndarray:
    """(S, length) index blocks of consecutive samples that are all valid."""
    starts = np.arange(0, n - length + 1, length)
    blocks = starts[:, None] + np.arange(length)[None, :]
    return blocks[valid[blocks].all(axis=1)]


def _lag(y0: np.ndarray, target: np.ndarray, rate: float, dt: np.ndarray) -> np.ndarray:
    """First-order response ``y' = rate (target - y)`` on (S, L) blocks, exact per step."""
    y = np.empty_like(target)
    y[:, 0] = y0
    a = 1.0 - np.exp(-rate * dt)
    for k in range(1, target.shape[1]):
        y[:, k] = y[:, k - 1] + a[:, k - 1] * (target[:, k - 1] - y[:, k - 1])
    return y


def _fit(residual, x0: Sequence[float], lower: Sequence[float]) -> np.ndarray:
    return least_squares(residual, x0, bounds=(lower, np.inf), x_scale="jac").x


def identify(log: FlightLog, initial: MotionModelParams | None = None,
             delays_ms: Sequence[float] = tuple(range(0, 201, 10)), segment_s: float = 2.0,
             tilt_command_limit: float = 1.0) -> IdentificationResult:
    """Fit c1..c8, the descent factor and the control delay to ``log``."""
    p0 = replace(initial or MotionModelParams(), tilt_command_limit=tilt_command_limit)
    dt_med = float(np.median(np.diff(log.t_s)))
    L = max(5, round(segment_s / dt_med))
    dt = np.diff(log.t_s, append=log.t_s[-1] + dt_med)

    def blocks_for(delay_s: float) -> tuple[np.ndarray, np.ndarray]:
        u = log.commands_at(log.t_s - delay_s)
        valid = log.active & ~np.all(u == 0.0, axis=1)
        return u, _segments(len(log.t_s), L, valid)

    def attitude_residual(c: np.ndarray, u: np.ndarray, B: np.ndarray) -> np.ndarray:
        ux = np.clip(u[:, 0], -tilt_command_limit, tilt_command_limit)[B]
        uy = np.clip(u[:, 1], -tilt_command_limit, tilt_command_limit)[B]
        pit = _lag(log.pitch[B][:, 0], c[1] * ux, c[0], dt[B])
        rol = _lag(log.roll[B][:, 0], -c[1] * uy, c[0], dt[B])
        return np.concatenate([(pit - log.pitch[B]).ravel(), (rol - log.roll[B]).ravel()])

    best = None
    for d in delays_ms:
        u, B = blocks_for(d * 1e-3)
        if len(B) == 0:
            continue
        c = _fit(lambda c, u=u, B=B: attitude_residual(c, u, B), (p0.c3, p0.c4), (0.01, 0.0))
        cost = float(np.mean(attitude_residual(c, u, B) ** 2))
        if best is None or cost < best[0]:
            best = (cost, d, c, u, B)
    if best is None:
        raise DatasetError("no usable segment: the log needs flight with non-zero commands")
    cost_att, delay, (c3, c4), u, B = best
    c5, c6, r_yaw = _fit_yaw(log, u, B, dt, p0)
    c1, c2, r_xy = _fit_horizontal(log, B, dt, p0)
    c7, c8, k, r_z = _fit_vertical(log, u, B, dt, p0)
    params = replace(p0, c1=c1, c2=c2, c3=c3, c4=c4, c5=c5, c6=c6, c7=c7, c8=c8,
                     descent_factor=k)
    rms = {"attitude": math.sqrt(cost_att), "yaw": r_yaw, "horizontal": r_xy, "vertical": r_z}
    return IdentificationResult(params, float(delay), rms, len(B))


def _fit_yaw(log: FlightLog, u: np.ndarray, B: np.ndarray, dt: np.ndarray,
             p0: MotionModelParams) -> tuple[float, float, float]:
    """Yaw rate lag (c5, c6): yaw integrated from the simulated rate. Each segment's initial
    rate is a free parameter too (differentiating the yaw to get it would be too noisy)."""
    n = len(B)
    rate0 = np.gradient(log.yaw, log.t_s)[B][:, 0]

    def residual(c: np.ndarray) -> np.ndarray:
        r = _lag(c[2:], c[1] * u[:, 3][B], c[0], dt[B])
        yaw = log.yaw[B][:, :1] + np.concatenate(
            [np.zeros((n, 1)), np.cumsum(r[:, :-1] * dt[B][:, :-1], axis=1)], axis=1)
        return (yaw - log.yaw[B]).ravel()

    lower = [0.01, 0.0] + [-np.inf] * n
    c = least_squares(residual, [p0.c5, p0.c6, *rate0], bounds=(lower, np.inf)).x
    return float(c[0]), float(c[1]), float(np.sqrt(np.mean(residual(c) ** 2)))


def _map_velocity(log: FlightLog) -> np.ndarray:
    """(N, 3) navdata velocity in a frame aligned with the navdata yaw (its offset cancels)."""
    if log.velocity_frame is VelocityFrame.BODY:
        vz = np.nan_to_num(log.vz)
        return np.array([rpy_to_matrix(r, p, y) @ (a, b, c) for r, p, y, a, b, c in zip(
            log.roll, log.pitch, log.yaw, log.vx, log.vy, vz, strict=True)])
    c, s = np.cos(log.yaw), np.sin(log.yaw)
    return np.column_stack([c * log.vx - s * log.vy, s * log.vx + c * log.vy, log.vz])


def _fit_horizontal(log: FlightLog, B: np.ndarray, dt: np.ndarray,
                    p0: MotionModelParams) -> tuple[float, float, float]:
    """(c1, c2): ``v' = c1 (c2 f(roll, pitch, yaw) - v)`` with the measured attitude."""
    v = _map_velocity(log)
    vmx, vmy = v[:, 0], v[:, 1]
    f = np.array([tilt_force(r, p, y) for r, p, y in zip(log.roll, log.pitch, log.yaw,
                                                         strict=True)])

    def residual(c: np.ndarray) -> np.ndarray:
        sx = _lag(vmx[B][:, 0], c[1] * f[:, 0][B], c[0], dt[B])
        sy = _lag(vmy[B][:, 0], c[1] * f[:, 1][B], c[0], dt[B])
        return np.concatenate([(sx - vmx[B]).ravel(), (sy - vmy[B]).ravel()])

    c = _fit(residual, (p0.c1, p0.c2), (0.01, 0.0))
    return float(c[0]), float(c[1]), float(np.sqrt(np.mean(residual(c) ** 2)))


def _fit_vertical(log: FlightLog, u: np.ndarray, B: np.ndarray, dt: np.ndarray,
                  p0: MotionModelParams) -> tuple[float, float, float, float]:
    """(c7, c8, descent factor) on navdata vz, or on the altitude if vz is missing."""
    uz = u[:, 2][B]
    use_vz = bool(np.all(np.isfinite(log.vz[B])))
    vz_map = _map_velocity(log)[:, 2]
    vz0 = vz_map[B][:, 0] if use_vz else np.gradient(log.altitude, log.t_s)[B][:, 0]

    def residual(c: np.ndarray) -> np.ndarray:
        target = c[1] * uz * np.where(uz < 0, c[2], 1.0)
        vz = _lag(vz0, target, c[0], dt[B])
        if use_vz:
            return (vz - vz_map[B]).ravel()
        h = log.altitude[B][:, :1] + np.concatenate(
            [np.zeros((len(B), 1)), np.cumsum(vz[:, :-1] * dt[B][:, :-1], axis=1)], axis=1)
        return (h - log.altitude[B]).ravel()

    c = _fit(residual, (p0.c7, p0.c8, p0.descent_factor), (0.01, 0.0, 0.1))
    return float(c[0]), float(c[1]), float(c[2]), float(np.sqrt(np.mean(residual(c) ** 2)))
