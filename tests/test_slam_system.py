"""The SLAM facade on synthetic image sequences (no simulator): initialisation, tracking
accuracy, relocalisation after a blackout, garbage frames, predictions, the threaded mapper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monoexplore.errors import SensorError
from monoexplore.eval.trajectory import umeyama
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.slam import Slam, SlamConfig, SlamEvent, SlamState, TrackingQuality
from monoexplore.slam.se3 import rotation_angle
from test_slam_scene import box_room, image_msg, sideways_then_arc

DT_NS = 33_333_333



@pytest.fixture(scope="module")
def scene():
    return box_room()


@pytest.fixture(scope="module")
def flight(scene):
    """0.4 m sideways (initialisation), then an arc turning +-35 deg: 70 of 100 frames."""
    traj = sideways_then_arc(100)[:70]
    return traj, [scene.render(T) for T in traj]


def run(frames, poses=None, slam=None, start=0, **kw):
    slam = slam or Slam(ardrone_front_camera(), SlamConfig(**kw), inline_mapper=True)
    out = []
    for i, rgb in enumerate(frames):
        pred = None if poses is None else poses[i]
        out.append(slam.process(image_msg(rgb, start + i, (start + i + 1) * DT_NS), pred))
    return slam, out


def alignment(results, truth):
    idx = [i for i, r in enumerate(results) if r.quality is not TrackingQuality.LOST
           and r.T_world_cam is not None]
    est = np.array([results[i].T_world_cam[:3, 3] for i in idx])
    ref = np.array([truth[i][:3, 3] for i in idx])
    al = umeyama(est, ref)
    err = np.linalg.norm(al.apply(est) - ref, axis=1)
    return al, idx, err


@pytest.fixture(scope="module")
def tracked(flight):
    _traj, frames = flight
    slam, res = run(frames)
    yield slam, res
    slam.close()


def test_initialises_and_tracks_every_frame_after(tracked, flight) -> None:
    slam, res = tracked
    first = next(i for i, r in enumerate(res) if SlamEvent.INITIALISED in r.events)
    assert first < 25
    assert all(r.T_world_cam is None for r in res[:first])
    after = res[first:]
    assert all(r.quality is not TrackingQuality.LOST for r in after)
    assert sum(r.quality is TrackingQuality.GOOD for r in after) / len(after) > 0.95
    assert slam.lost_events == 0 and slam.state is SlamState.TRACKING


def test_trajectory_matches_the_truth_after_sim3_alignment(tracked, flight) -> None:
    traj, _ = flight
    _, res = tracked
    al, idx, err = alignment(res, traj)
    path = sum(np.linalg.norm(traj[i + 1][:3, 3] - traj[i][:3, 3]) for i in range(len(traj) - 1))
    assert np.sqrt(np.mean(err**2)) < 0.01  # 1 cm on a ~2 m path
    assert path > 1.5
    for i in idx:  # orientations too, through the alignment's rotation
        R = al.R @ res[i].T_world_cam[:3, :3]
        assert np.rad2deg(rotation_angle(R @ traj[i][:3, :3].T)) < 0.5


def test_map_snapshot_describes_points_and_observers(tracked) -> None:
    slam, _ = tracked
    snap = slam.map_snapshot()
    assert snap.n_keyframes >= 3 and snap.n_points > 300
    assert snap.points.shape == (snap.n_points, 3) and np.isfinite(snap.points).all()
    assert (snap.n_obs >= 2).all()
    counts = np.bincount(snap.obs_point_index, minlength=snap.n_points)
    assert np.array_equal(counts, snap.n_obs)
    assert set(snap.source_keyframe) <= set(snap.keyframe_ids)
    assert np.allclose(snap.keyframe_poses[0], np.eye(4))  # the first keyframe is the origin


def test_garbage_frames_are_rejected_without_corrupting_the_map(flight) -> None:
    traj, frames = flight
    slam, res = run(frames[:50])
    try:
        before = slam.map_snapshot()
        rng = np.random.default_rng(0)
        noise = rng.integers(0, 256, frames[0].shape, dtype=np.uint8)
        black = np.zeros_like(frames[0])
        for k, junk in enumerate([black, noise]):
            r = slam.process(image_msg(junk, 50 + k, (51 + k) * DT_NS))
            assert r.quality is TrackingQuality.LOST
            assert SlamEvent.KEYFRAME_ADDED not in r.events
        with pytest.raises(SensorError, match="calibration is 640x360"):
            slam.process(image_msg(frames[0][:, :320], 52, 53 * DT_NS))
        with pytest.raises(SensorError, match="uint8"):
            slam.process(image_msg(frames[0].astype(np.float32), 52, 53 * DT_NS))
        with pytest.raises(SensorError, match="not after"):
            slam.process(image_msg(frames[52], 52, 10 * DT_NS))
        with pytest.raises(SensorError, match="4x4"):
            slam.process(image_msg(frames[52], 52, 53 * DT_NS), np.eye(3))
        after = slam.map_snapshot()
        assert after.version == before.version
        assert np.array_equal(after.points, before.points)
        _, res2 = run(frames[52:], slam=slam, start=52)
        assert slam.lost_events == 0  # two bad frames are not a loss
        assert all(r.quality is not TrackingQuality.LOST for r in res2)
        _al, _, err = alignment(res + res2, traj[:50] + traj[52:])
        assert np.sqrt(np.mean(err**2)) < 0.01
    finally:
        slam.close()


def test_prediction_disagreeing_with_the_image_is_never_good(flight) -> None:
    _traj, frames = flight
    slam, res = run(frames[:40])
    try:
        T = res[-1].T_world_cam
        turned = T.copy()
        R = np.array([[math.cos(0.5), 0, math.sin(0.5)], [0, 1, 0], [-math.sin(0.5), 0,
                                                                    math.cos(0.5)]])
        turned[:3, :3] = T[:3, :3] @ R  # 29 deg off: the image says otherwise
        r = slam.process(image_msg(frames[40], 40, 41 * DT_NS), turned)
        assert r.quality is TrackingQuality.LOST
        r = slam.process(image_msg(frames[41], 41, 42 * DT_NS), T)  # a sane prediction
        assert r.quality is TrackingQuality.GOOD
    finally:
        slam.close()


def test_known_baseline_gives_metric_scale(flight) -> None:
    traj, frames = flight
    slam = Slam(ardrone_front_camera(), SlamConfig(), inline_mapper=True)
    with pytest.raises(SensorError, match="positive"):
        slam.set_known_baseline(-1.0)
    # baseline of the initialisation = distance flown between the two initial keyframes
    probe, pres = run(frames[:30])
    first = next(i for i, r in enumerate(pres) if SlamEvent.INITIALISED in r.events)
    probe.close()
    slam.set_known_baseline(float(np.linalg.norm(traj[first][:3, 3] - traj[0][:3, 3])))
    slam, res = run(frames[:45], slam=slam)
    try:
        al, _, _ = alignment(res, traj[:45])
        assert al.scale == pytest.approx(1.0, abs=0.05)
    finally:
        slam.close()


def test_threaded_mapper_tracks_and_shuts_down(flight) -> None:
    traj, frames = flight
    with Slam(ardrone_front_camera(), SlamConfig(), inline_mapper=False) as slam:
        _, res = run(frames, slam=slam)
        slam.wait_for_mapper()
        assert slam.map_snapshot().n_keyframes >= 3
        assert all(r.quality is not TrackingQuality.LOST
                   for r in res if r.T_world_cam is not None)
        _al, _, err = alignment(res, traj)
        assert np.sqrt(np.mean(err**2)) < 0.02
    assert slam._mapper is not None and slam._mapper._thread is None  # joined


def test_a_reset_never_waits_for_the_old_maps_mapper() -> None:
    """Issue 15: a map reset used to join the mapper's thread, so the tracker's thread -- on
    hardware the control loop -- waited for its current step (2.6 s through the Tello
    emulator: the mission landed on stale navdata). The old mapper is stopped and left to
    end on its own; the new map has its own; close() still waits for both."""
    import threading

    release = threading.Event()
    with Slam(ardrone_front_camera(), SlamConfig(ba_worker_process=False),
              inline_mapper=False) as slam:
        old = slam._mapper
        assert old is not None
        old.core.add_keyframe = lambda kf, abort=None: release.wait(30)  # a long step
        old._queue.put(object())  # the mapper takes it and is busy until released
        while not old._busy.is_set():
            release.wait(0.01)
        slam.reset()  # returns while the old mapper is still inside its step
        assert old.running and not release.is_set()
        assert slam._mapper is not old and slam._mapper.running
        release.set()
    assert not old.running and slam._finishing == {}
