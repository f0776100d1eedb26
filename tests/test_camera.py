import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from monoexplore.errors import CalibrationError
from monoexplore.geometry.camera import CameraModel, ardrone_front_camera


def test_ardrone_camera_has_81_degree_horizontal_fov() -> None:
    cam = ardrone_front_camera()
    assert (cam.width, cam.height) == (640, 360)
    assert math.degrees(cam.horizontal_fov_rad()) == pytest.approx(81.0, abs=0.2)


def test_camera_info_yaml_round_trip(tmp_path: Path) -> None:
    cam = ardrone_front_camera()
    path = tmp_path / "front.yaml"
    cam.save_yaml(path)
    info = yaml.safe_load(path.read_text())
    assert info["distortion_model"] == "plumb_bob"
    assert len(info["projection_matrix"]["data"]) == 12
    assert CameraModel.load_yaml(path) == cam


def test_project_then_undistort_is_identity() -> None:
    cam = ardrone_front_camera()
    rng = np.random.default_rng(1)
    xy = rng.uniform([-0.8, -0.4], [0.8, 0.4], size=(200, 2))
    pts = np.column_stack([xy * 3.0, np.full(200, 3.0)])
    px = cam.project(pts)
    assert np.allclose(cam.undistort_points(px), xy, atol=1e-6)


def test_project_matches_opencv() -> None:
    import cv2

    cam = ardrone_front_camera()
    pts = np.array([[0.3, -0.2, 2.0], [-1.0, 0.4, 3.0], [0.0, 0.0, 1.0]])
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    assert np.allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-9)


def _info() -> dict:
    return ardrone_front_camera().to_camera_info()


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda i: i.pop("camera_matrix"), "camera_matrix"),
        (lambda i: i["camera_matrix"].update(data=[1, 2, 3]), "camera_matrix"),
        (lambda i: i.update(distortion_model="fisheye9"), "distortion_model"),
        (lambda i: i["camera_matrix"]["data"].__setitem__(0, float("nan")), "non-finite"),
        (lambda i: i["camera_matrix"]["data"].__setitem__(0, -5.0), "focal"),
        (lambda i: i["camera_matrix"]["data"].__setitem__(2, 5000.0), "principal point"),
        (lambda i: i.update(image_width="640"), "image_width"),
        (lambda i: i["distortion_coefficients"].update(data=[0.1]), "distortion_coefficients"),
    ],
)
def test_wrong_calibration_is_rejected_with_a_clear_message(mutate, needle: str) -> None:
    info = _info()
    mutate(info)
    with pytest.raises(CalibrationError, match=needle):
        CameraModel.from_camera_info(info)


def test_missing_or_broken_calibration_file(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="not found"):
        CameraModel.load_yaml(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera_matrix: [unclosed\n")
    with pytest.raises(CalibrationError, match="YAML"):
        CameraModel.load_yaml(bad)
