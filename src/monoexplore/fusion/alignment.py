"""SLAM frame -> map frame: a similarity ``p_map = s R p_slam + t``.

* rotation: from gravity and heading -- the filter's attitude (navdata roll/pitch, yaw relative
  to take-off) gives ``R_map_cam``; averaged over the first tracked frames,
  ``R = mean(R_map_cam_i R_slam_cam_i^T)`` (chordal mean, projected onto SO(3) by SVD);
* scale: the ML scale estimate (:mod:`monoexplore.fusion.scale`);
* translation: the least-squares fit of the same frames' positions,
  ``t = mean(p_map_i - s R p_slam_i)``;
* rescale about a fixed map point ``f`` (tum_ardrone): ``t' = f - s' R p_f``, ``p_f`` being
  ``f`` in SLAM coordinates, so ``f`` maps to itself and every other point moves to
  ``f + (s'/s)(p - f)`` -- the rule the exploration grid applies (thesis §5.2.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monoexplore.geometry.transforms import R_BODY_CAM, make_T, matrix_to_rpy, rpy_to_matrix


@dataclass(frozen=True)
class Similarity:
    """``p_map = scale * R @ p_slam + t``."""

    scale: float
    R: np.ndarray
    t: np.ndarray

    def apply(self, p_slam: np.ndarray) -> np.ndarray:
        """Map (N, 3) or (3,) SLAM points into the map frame."""
        p = np.asarray(p_slam, dtype=float)
        return self.scale * p @ self.R.T + self.t

    def inverse_apply(self, p_map: np.ndarray) -> np.ndarray:
        p = np.asarray(p_map, dtype=float)
        return (p - self.t) @ self.R / self.scale

    def camera_in_map(self, T_slam_cam: np.ndarray) -> np.ndarray:
        """``T_map_cam`` (rigid, metric) of a SLAM camera pose."""
        return make_T(self.R @ T_slam_cam[:3, :3], self.apply(T_slam_cam[:3, 3]))

    def rescaled_about(self, new_scale: float, fixed_point_map: np.ndarray) -> Similarity:
        """Same rotation, new scale, translation chosen so ``fixed_point_map`` stays still."""
        f = np.asarray(fixed_point_map, dtype=float)
        p_f = self.inverse_apply(f)
        return Similarity(float(new_scale), self.R, f - new_scale * self.R @ p_f)

    def shifted(self, dt: np.ndarray) -> Similarity:
        return Similarity(self.scale, self.R, self.t + np.asarray(dt, dtype=float))


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix to ``M`` (Frobenius norm), via SVD."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def camera_pose_from_state(roll: float, pitch: float, yaw: float, position: np.ndarray,
                           t_body_cam: np.ndarray, R_body_cam: np.ndarray = R_BODY_CAM
                           ) -> np.ndarray:
    """``T_map_cam`` of a body with the given attitude and position (camera at ``t_body_cam``,
    its axes ``R_body_cam`` in the body: level by default)."""
    R_mb = rpy_to_matrix(roll, pitch, yaw)
    return make_T(R_mb @ R_body_cam, np.asarray(position, dtype=float) + R_mb @ t_body_cam)


def body_pose_from_camera(T_map_cam: np.ndarray, t_body_cam: np.ndarray,
                          R_body_cam: np.ndarray = R_BODY_CAM) -> np.ndarray:
    """(x, y, z, roll, pitch, yaw) of the body carrying a camera at ``T_map_cam``."""
    R_mb = T_map_cam[:3, :3] @ R_body_cam.T
    p = T_map_cam[:3, 3] - R_mb @ t_body_cam
    return np.array([p[0], p[1], p[2], *matrix_to_rpy(R_mb)])


def align_rotation(R_map_cam: list[np.ndarray], R_slam_cam: list[np.ndarray]) -> np.ndarray:
    """``R_map_slam`` averaged over corresponding camera orientations."""
    M = sum(Rm @ Rs.T for Rm, Rs in zip(R_map_cam, R_slam_cam, strict=True))
    return project_to_so3(np.asarray(M))


def align_translation(p_map: np.ndarray, p_slam: np.ndarray, scale: float,
                      R: np.ndarray) -> np.ndarray:
    """Least-squares ``t`` for ``p_map ~ scale R p_slam + t``."""
    return np.mean(np.asarray(p_map) - scale * np.asarray(p_slam) @ R.T, axis=0)


def is_rigid_transform(T: np.ndarray, tol: float = 1e-3) -> bool:
    """Finite 4x4 with an orthonormal, right-handed rotation and a [0 0 0 1] last row."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return (np.allclose(R.T @ R, np.eye(3), atol=tol) and np.linalg.det(R) > 0
            and np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol))
