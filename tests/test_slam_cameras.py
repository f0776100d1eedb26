"""Issue 15 item 3: the SLAM on other cameras than the simulator's. The same rendered flight
(the ray-cast box room of test_slam_scene, through each camera's own distortion) seen by the
AR.Drone's 640x360 (16:9, 81 deg) and the Tello's 960x720 (4:3, ~55 deg) calibrations: both
initialise, track, and follow the true trajectory after a Sim(3) alignment."""

from __future__ import annotations

import numpy as np
import pytest

from monoexplore.eval.trajectory import umeyama
from monoexplore.geometry.camera import ardrone_front_camera, tello_camera
from monoexplore.slam import Slam, SlamConfig, SlamEvent, TrackingQuality
from test_slam_scene import box_room, image_msg, sideways_then_arc

DT_NS = 33_333_333
CAMERAS = {"ardrone_640x360": ardrone_front_camera, "tello_960x720": tello_camera}


@pytest.fixture(scope="module", params=sorted(CAMERAS))
def flown(request):
    camera = CAMERAS[request.param]()
    scene = box_room(camera)
    traj = sideways_then_arc(100)[:70]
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
