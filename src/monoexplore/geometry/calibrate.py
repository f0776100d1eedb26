"""Camera calibration from chessboard views (issue 15): the intrinsics and plumb-bob
distortion of a real drone's camera, written as the ROS ``camera_info`` YAML that every
flying command reads (:meth:`CameraModel.load_yaml`).

OpenCV does the work (Zhang's method): ``findChessboardCorners`` + ``cornerSubPix`` on each
view, then ``calibrateCamera`` on every view where the whole board was found. A view where
it was not is skipped and counted; fewer than ``min_views`` usable views, or views of
different sizes, is an error that says so.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monoexplore.errors import CalibrationError
from monoexplore.geometry.camera import CameraModel

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    camera: CameraModel
    rms_px: float  # RMS reprojection error over every corner of every used view
    views_used: int
    views_skipped: int  # no whole board found


def parse_board(text: str) -> tuple[int, int]:
    """``COLSxROWS`` inner corners, e.g. ``9x6`` (both >= 3)."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise CalibrationError(f"--board must be COLSxROWS inner corners like 9x6, got {text!r}")
    cols, rows = int(parts[0]), int(parts[1])
    if cols < 3 or rows < 3:
        raise CalibrationError(f"--board needs at least 3x3 inner corners, got {text!r}")
    return cols, rows


def board_points(board: tuple[int, int], square_m: float) -> np.ndarray:
    """The board's inner corners in its own plane (z = 0), row by row, metres (N, 3)."""
    cols, rows = board
    g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
    return np.hstack([g * np.float32(square_m), np.zeros((len(g), 1), np.float32)])


def find_corners(grey: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 1, 2) float32, or None when the whole board is not seen."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, board, flags=flags)
    if not found:
        return None
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    return cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), crit)


def calibrate(images: Iterable[np.ndarray], board: tuple[int, int], square_m: float,
              min_views: int = 5, name: str = "front") -> CalibrationResult:
    """Calibrate from chessboard views (grey or RGB arrays of one size)."""
    if not (math.isfinite(square_m) and square_m > 0):
        raise CalibrationError(f"--square must be a positive length in metres, got {square_m}")
    obj = board_points(board, square_m)
    obj_pts, img_pts, size, skipped = [], [], None, 0
    for i, img in enumerate(images):
        a = np.asarray(img)
        grey = a if a.ndim == 2 else cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
        if grey.dtype != np.uint8:
            raise CalibrationError(f"view {i}: expected 8-bit images, got {grey.dtype}")
        s = (grey.shape[1], grey.shape[0])
        if size is None:
            size = s
        elif s != size:
            raise CalibrationError(f"view {i} is {s[0]}x{s[1]}, the first was "
                                   f"{size[0]}x{size[1]}: one camera, one image size")
        c = find_corners(grey, board)
        if c is None:
            skipped += 1
            continue
        obj_pts.append(obj)
        img_pts.append(c)
    if size is None:
        raise CalibrationError("no images to calibrate from")
    if len(img_pts) < min_views:
        raise CalibrationError(
            f"the {board[0]}x{board[1]} board was found in {len(img_pts)} of "
            f"{len(img_pts) + skipped} views; calibration needs at least {min_views} "
            "(check --board: inner corners, not squares)")
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
    d = np.asarray(dist, dtype=float).ravel()
    d = np.concatenate([d, np.zeros(max(0, 5 - len(d)))])[:5]
    cam = CameraModel(int(size[0]), int(size[1]), float(K[0, 0]), float(K[1, 1]),
                      float(K[0, 2]), float(K[1, 2]), *(float(v) for v in d), name=name)
    return CalibrationResult(cam, float(rms), len(img_pts), skipped)


def images_in(folder: str | Path) -> Iterator[np.ndarray]:
    """The images of a folder, by name (RGB)."""
    root = Path(folder)
    if not root.is_dir():
        raise CalibrationError(f"--images {root}: not a folder")
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise CalibrationError(f"--images {root}: no image files ({', '.join(IMAGE_SUFFIXES)})")
    for p in files:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise CalibrationError(f"{p}: not a readable image")
        yield cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def video_frames(path: str | Path, every: int = 10) -> Iterator[np.ndarray]:
    """Every ``every``-th frame of a video file (RGB)."""
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"--video {p}: no such file")
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        raise CalibrationError(f"--video {p}: not a video OpenCV can read")
    try:
        i = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if i % every == 0:
                yield cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            i += 1
    finally:
        cap.release()
