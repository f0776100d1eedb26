"""Issue 15 item 3: the SLAM on other cameras than the simulator's. The same rendered flight
(the ray-cast box room of test_slam_scene, through each camera's own distortion) seen by the
AR.Drone's 640x360 (16:9, 81 deg) and the Tello's 960x720 (4:3, ~55 deg) calibrations, each
on its own mount (the AR.Drone's camera level, the Tello's pitched down 12 deg): both
initialise, track, and follow the true trajectory after a Sim(3) alignment."""

from __future__ import annotations

import numpy as np
import pytest

from monoexplore.backends.registry import TELLO_CAMERA_PITCH_DOWN_RAD
from monoexplore.eval.trajectory import umeyama
from monoexplore.geometry.camera import ardrone_front_camera, tello_camera
from monoexplore.geometry.transforms import R_BODY_CAM, body_cam_rotation, make_T
from monoexplore.slam import Slam, SlamConfig, SlamEvent, TrackingQuality
from test_slam_scene import box_room, image_msg, sideways_then_arc

DT_NS = 33_333_333
CAMERAS = {"ardrone_640x360": (ardrone_front_camera, 0.0),
           "tello_960x720": (tello_camera, TELLO_CAMERA_PITCH_DOWN_RAD)}


def mounted(T_world_cam: np.ndarray, pitch_down_rad: float) -> np.ndarray:
    """The level camera's pose re-mounted ``pitch_down_rad`` below level on the same body."""
    return T_world_cam @ make_T(R_BODY_CAM.T @ body_cam_rotation(pitch_down_rad), np.zeros(3))


@pytest.fixture(scope="module", params=sorted(CAMERAS))
def flown(request):
    factory, pitch = CAMERAS[request.param]
    camera = factory()
    scene = box_room(camera)
    traj = [mounted(T, pitch) for T in sideways_then_arc(100)[:70]]
    slam = Slam(camera, SlamConfig(), inline_mapper=True)
    res = [slam.process(image_msg(scene.render(T), i, (i + 1) * DT_NS), None)
           for i, T in enumerate(traj)]
    yield camera, traj, slam, res
    slam.close()


def test_each_camera_initialises_and_tracks(flown) -> None:
    camera, _traj, slam, res = flown
    assert (camera.width, camera.height) in ((640, 360), (960, 720))
    first = next(i for i, r in enumerate(res) if SlamEvent.INITIALISED in r.events)
    assert first < 25
    after = res[first:]
    assert all(r.quality is not TrackingQuality.LOST for r in after)
    assert sum(r.quality is TrackingQuality.GOOD for r in after) / len(after) > 0.9
    assert slam.lost_events == 0


def test_each_camera_follows_the_true_trajectory(flown) -> None:
    _camera, traj, _slam, res = flown
    idx = [i for i, r in enumerate(res) if r.T_world_cam is not None
           and r.quality is not TrackingQuality.LOST]
    est = np.array([res[i].T_world_cam[:3, 3] for i in idx])
    ref = np.array([traj[i][:3, 3] for i in idx])
    al = umeyama(est, ref)
    err = np.linalg.norm(al.apply(est) - ref, axis=1)
    assert len(idx) > 45
    assert np.sqrt(np.mean(err ** 2)) < 0.02  # 2 cm on a ~2 m path, whatever the image size


def test_the_tello_mount_looks_12_degrees_below_level() -> None:
    """The re-mounted poses the Tello's flight is rendered from: optical axis 12 deg below
    the level camera's, the image's x axis unchanged (a pitch, not a roll)."""
    T = sideways_then_arc(100)[0]
    P = mounted(T, TELLO_CAMERA_PITCH_DOWN_RAD)
    down = np.degrees(np.arcsin(-P[2, 2]))  # world z of the optical axis
    assert down - np.degrees(np.arcsin(-T[2, 2])) == pytest.approx(12.0, abs=1e-9)
    assert np.allclose(P[:3, 0], T[:3, 0])
