"""Trajectory evaluation: Umeyama alignment (SE(3) or Sim(3)), absolute trajectory error, and
TUM-format trajectory files (``t x y z qx qy qz qw``, as ``evo_ape tum ref est -a -s``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monoexplore.errors import DatasetError
from monoexplore.geometry.transforms import make_T, matrix_to_quat, quat_to_matrix


@dataclass(frozen=True)
class Alignment:
    scale: float
    R: np.ndarray
    t: np.ndarray

    def apply(self, pts: np.ndarray) -> np.ndarray:
        return self.scale * pts @ self.R.T + self.t


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> Alignment:
    """Least-squares ``dst ~ s R src + t`` (Umeyama 1991, eqs. 40-42), points (N, 3)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"umeyama needs two (N, 3) arrays, got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise ValueError("umeyama needs at least 3 point pairs")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    var_s = (xs * xs).sum() / len(src)
    s = float(np.trace(np.diag(D) @ S) / var_s) if with_scale and var_s > 0 else 1.0
    return Alignment(s, R, mu_d - s * R @ mu_s)


def ate_rmse(est_xyz: np.ndarray, ref_xyz: np.ndarray,
             sim3: bool = True) -> tuple[float, Alignment]:
    """RMSE of the positions after aligning the estimate onto the reference."""
    al = umeyama(est_xyz, ref_xyz, with_scale=sim3)
    err = np.linalg.norm(al.apply(est_xyz) - ref_xyz, axis=1)
    return float(np.sqrt(np.mean(err**2))), al


def associate(t_est: np.ndarray, t_ref: np.ndarray,
              max_dt_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i_est, i_ref) matching each estimate to the nearest reference stamp."""
    t_est, t_ref = np.asarray(t_est, np.int64), np.asarray(t_ref, np.int64)
    if len(t_ref) == 0 or len(t_est) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    order = np.argsort(t_ref)
    tr = t_ref[order]
    if len(tr) > 1:
        j = np.clip(np.searchsorted(tr, t_est), 1, len(tr) - 1)
        j = np.where(np.abs(tr[j - 1] - t_est) <= np.abs(tr[j] - t_est), j - 1, j)
    else:
        j = np.zeros(len(t_est), int)
    ok = np.abs(tr[j] - t_est) <= max_dt_ns
    return np.flatnonzero(ok), order[j[ok]]


def write_tum(path: str | Path, stamps_ns: np.ndarray, poses: np.ndarray) -> None:
    """One line per pose: stamp (s), position, quaternion (x, y, z, w)."""
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, T in zip(np.asarray(stamps_ns), np.asarray(poses), strict=True):
        q = matrix_to_quat(T[:3, :3])
        p = T[:3, 3]
        lines.append(f"{int(t) / 1e9:.9f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} "
                     f"{q[0]:.8f} {q[1]:.8f} {q[2]:.8f} {q[3]:.8f}")
    Path(path).write_text("\n".join(lines) + "\n")


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_ns (N,), poses (N, 4, 4)) from a TUM trajectory file (fields separated by
    spaces or commas; ``#`` comments). A line that is not 8 finite numbers is refused."""
    p = Path(path)
    stamps, poses = [], []
    try:
        text = p.read_text()
    except FileNotFoundError as exc:
        raise DatasetError(f"{p}: trajectory file not found") from exc
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            v = [float(x) for x in parts]
        except ValueError as exc:
            raise DatasetError(f"{p}:{n}: not numbers: {line!r}") from exc
        if len(v) != 8 or not all(math.isfinite(x) for x in v):
            raise DatasetError(f"{p}:{n}: expected 8 finite numbers (t x y z qx qy qz qw)")
        stamps.append(round(v[0] * 1e9))
        poses.append(make_T(quat_to_matrix((v[4], v[5], v[6], v[7])), np.array(v[1:4])))
    return np.array(stamps, np.int64), np.array(poses).reshape(-1, 4, 4)
