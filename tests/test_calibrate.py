"""Camera calibration (issue 15): chessboard views drawn through a known camera model by the
simulator's board renderer give that model back; bad input is refused with one line."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest

from monoexplore.errors import CalibrationError
from monoexplore.geometry.calibrate import calibrate, parse_board
from monoexplore.geometry.camera import CameraModel, ardrone_front_camera
from monoexplore.sim.chessboard import board_pose, render_chessboard

BOARD, SQUARE = (9, 6), 0.04


def _views(camera: CameraModel, n: int = 14) -> list[np.ndarray]:
    poses = itertools.cycle([
        (0.55, 25, 0, (-0.18, -0.07)), (0.6, -25, 10, (0.18, 0.07)), (0.7, 0, 30, (0.0, 0.0)),
        (0.6, 15, -30, (0.18, 0.0)), (0.65, -20, -20, (-0.2, 0.08)), (0.8, 30, 15, (0.1, 0.1)),
        (0.55, -10, 25, (-0.15, 0.1)),
    ])
    return [render_chessboard(camera, board_pose(d, tx, ty, s, BOARD, SQUARE), BOARD, SQUARE,
                              seed=k)
            for k, (d, tx, ty, s) in zip(range(n), poses, strict=False)]


@pytest.fixture(scope="module")
def truth_and_views():
    cam = ardrone_front_camera()
    return cam, _views(cam)


def test_calibration_recovers_the_camera_that_drew_the_views(truth_and_views) -> None:
    truth, views = truth_and_views
    r = calibrate(views, BOARD, SQUARE)
    c = r.camera
    assert r.views_used == len(views) and r.views_skipped == 0
    assert r.rms_px < 0.3
    assert (c.width, c.height) == (640, 360)
    assert abs(c.fx / truth.fx - 1) < 0.01 and abs(c.fy / truth.fy - 1) < 0.01
    assert abs(c.cx - truth.cx) < 3.0 and abs(c.cy - truth.cy) < 3.0
    assert abs(c.k1 - truth.k1) < 0.03
    # what matters downstream: the same rays. Within the part of the image the views
    # covered they agree to a pixel; in the extreme corners (extrapolated) to 3 px
    def ray_error_px(px: np.ndarray) -> float:
        return float(np.abs(c.undistort_points(px) - truth.undistort_points(px)).max()
                     * truth.fx)

    inner = np.array([[u, v] for u in (60, 190, 320, 450, 580) for v in (40, 110, 180, 250, 320)],
                     float)
    corners = np.array([[5, 5], [635, 5], [5, 355], [635, 355]], float)
    assert ray_error_px(inner) < 1.0 and ray_error_px(corners) < 3.0


def test_views_without_a_whole_board_are_skipped_and_too_few_is_an_error(truth_and_views) -> None:
    truth, views = truth_and_views
    blank = np.full((truth.height, truth.width), 128, np.uint8)
    r = calibrate([*views[:6], blank, blank], BOARD, SQUARE)
    assert r.views_used == 6 and r.views_skipped == 2
    with pytest.raises(CalibrationError, match="found in 2 of 4 views"):
        calibrate([*views[:2], blank, blank], BOARD, SQUARE)
    with pytest.raises(CalibrationError, match="inner corners"):  # squares counted, not corners
        calibrate(views[:6], (10, 7), SQUARE)


def test_bad_boards_sizes_and_squares_are_refused(truth_and_views) -> None:
    _, views = truth_and_views
    for bad in ("9", "9x", "ax6", "2x6", "9x6x2"):
        with pytest.raises(CalibrationError, match="board"):
            parse_board(bad)
    assert parse_board("9x6") == (9, 6) and parse_board("7X5") == (7, 5)
    small = cv2.resize(views[0], (320, 180))
    with pytest.raises(CalibrationError, match="one image size"):
        calibrate([views[0], small], BOARD, SQUARE)
    with pytest.raises(CalibrationError, match="square"):
        calibrate(views, BOARD, 0.0)
    with pytest.raises(CalibrationError, match="no images"):
        calibrate([], BOARD, SQUARE)


def test_the_command_writes_a_camera_info_file_flying_commands_read(tmp_path, capsys,
                                                                    truth_and_views) -> None:
    from monoexplore.cli import main

    _, views = truth_and_views
    folder = tmp_path / "views"
    folder.mkdir()
    for k, v in enumerate(views[:8]):
        cv2.imwrite(str(folder / f"{k:02d}.png"), v)
    out = tmp_path / "camera.yaml"
    assert main(["calibrate", "--images", str(folder), "--board", "9x6", "--square", "0.04",
                 "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    cam = CameraModel.load_yaml(out)
    assert printed["views_used"] == 8 and abs(cam.fx - printed["fx"]) < 1e-9
    assert 75.0 < printed["horizontal_fov_deg"] < 90.0
    assert main(["calibrate", "--images", str(folder), "--board", "9x6", "--square", "0.04",
                 "--out", str(out)]) == 2  # exists: refused, nothing overwritten
    assert "exists" in capsys.readouterr().err
    assert main(["calibrate", "--images", str(tmp_path / "none"), "--board", "9x6",
                 "--square", "0.04", "--out", str(tmp_path / "c2.yaml")]) == 2
    assert not (tmp_path / "c2.yaml").exists()
