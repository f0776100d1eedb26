"""A chessboard in front of the simulated camera (issue 15: calibration without hardware).

Each pixel's ray through the camera model (its distortion undone exactly as a real lens
would have bent it) is intersected with the board's plane and the board's pattern sampled
there, 2 x 2 samples per pixel; sensor noise on top. What the calibration must recover is
the camera model that drew the views.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from monoexplore.geometry.camera import CameraModel


def board_pose(distance_m: float, tilt_x_deg: float, tilt_y_deg: float, shift_xy_m=(0.0, 0.0),
               board: tuple[int, int] = (9, 6), square_m: float = 0.04) -> np.ndarray:
    """``T_cam_board`` (4x4): the board's centre ``distance_m`` ahead (+ a shift), tilted."""
    cols, rows = board
    R = Rotation.from_euler("xy", [tilt_x_deg, tilt_y_deg], degrees=True).as_matrix()
    centre = np.array([(cols - 1) * square_m / 2, (rows - 1) * square_m / 2, 0.0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.array([shift_xy_m[0], shift_xy_m[1], distance_m]) - R @ centre
    return T


def render_chessboard(camera: CameraModel, T_cam_board: np.ndarray,
                      board: tuple[int, int] = (9, 6), square_m: float = 0.04,
                      noise: float = 2.0, seed: int = 0) -> np.ndarray:
    """A grey uint8 view of a board of ``board`` inner corners (white margin of one square)
    at ``T_cam_board``; background mid-grey."""
    h, w = camera.height, camera.width
    offs = (0.25, 0.75)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    acc = np.zeros((h, w))
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    Hinv = np.linalg.inv(np.column_stack([R[:, 0], R[:, 1], t]))
    cols, rows = board
    for du in offs:
        for dv in offs:
            px = np.stack([(u + du - 0.5).ravel(), (v + dv - 0.5).ravel()], axis=1)
            xy = camera.undistort_points(px)
            rays = np.column_stack([xy, np.ones(len(xy))])
            b = rays @ Hinv.T  # board plane coordinates, homogeneous
            front = b[:, 2] > 0
            bx, by = b[:, 0] / b[:, 2], b[:, 1] / b[:, 2]
            i, j = np.floor(bx / square_m + 1), np.floor(by / square_m + 1)  # squares 0..cols
            on_squares = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows)
            lo, hx, hy = -2 * square_m, (cols + 1) * square_m, (rows + 1) * square_m
            margin = (lo < bx) & (bx < hx) & (lo < by) & (by < hy)
            val = np.full(len(bx), 128.0)
            val[front & margin] = 235.0
            dark = front & on_squares & (((i + j) % 2) == 0)
            val[dark] = 20.0
            acc += val.reshape(h, w)
    img = acc / 4 + np.random.default_rng(seed).normal(0.0, noise, (h, w))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
