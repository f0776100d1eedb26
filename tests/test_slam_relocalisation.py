"""Relocalisation (thesis §3.1.1): after a blackout of black frames, and after a spin in place
that leaves the map; losses are reported once each and no GOOD pose is wild."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monoexplore.slam import SlamEvent, TrackingQuality
from monoexplore.slam.se3 import rotation_angle
from test_slam_scene import box_room, pose, sideways_then_arc
from test_slam_system import DT_NS, alignment, run  # noqa: F401


@pytest.fixture(scope="module")
def scene():
    return box_room()


@pytest.fixture(scope="module")
def flight(scene):
    traj = sideways_then_arc(100)[:60]
    return traj, [scene.render(T) for T in traj]


def test_relocalises_after_a_blackout(scene, flight) -> None:
    """12 black frames; meanwhile the camera flies back over mapped space (10 frames' worth)."""
    traj, frames = flight
    black = np.zeros_like(frames[0])
    order = list(range(60)) + [-1] * 12 + list(range(50, 35, -1))
    seq = [frames[i] if i >= 0 else black for i in order]
    truth = [traj[i] if i >= 0 else None for i in order]
    slam, res = run(seq)
    try:
        lost = [i for i, r in enumerate(res) if SlamEvent.LOST in r.events]
        back = [i for i, r in enumerate(res) if SlamEvent.RELOCALISED in r.events]
        assert len(lost) == 1 and 60 <= lost[0] < 64  # after lost_after_bad_frames black frames
        assert len(back) == 1 and back[0] <= 74
        assert all(SlamEvent.FRAME_REJECTED in r.events for r in res[60:72])
        versions = {r.map_version for r in res[60:72]}
        assert len(versions) == 1  # nothing was added to the map in the dark
        assert slam.lost_events == 1 and slam.relocalisations == 1
        al, _idx, _err = alignment(res[:60], traj[:60])
        after = [i for i in range(back[0], len(res)) if res[i].quality is not TrackingQuality.LOST]
        assert len(after) == len(res) - back[0]
        est = np.array([res[i].T_world_cam[:3, 3] for i in after])
        ref = np.array([truth[i][:3, 3] for i in after])
        assert np.max(np.linalg.norm(al.apply(est) - ref, axis=1)) < 0.03
    finally:
        slam.close()


def test_rotation_loses_honestly_and_relocalises(scene) -> None:
    """Slide (initialise), spin a full turn in place at 90 deg/s, come back to the start view:
    a loss may happen, is reported, no GOOD pose is wild, and it relocalises."""
    traj = [pose(1.5, 2.0 + 0.4 * i / 20, 1.2, 0.0) for i in range(21)]
    traj += [pose(1.5, 2.4, 1.2, math.radians(3.0 * k)) for k in range(1, 121)]
    traj += [pose(1.5, 2.4 - 0.01 * k, 1.2, 0.0) for k in range(1, 11)]
    frames = [scene.render(T) for T in traj]
    slam, res = run(frames)
    try:
        ref = next(i for i, r in enumerate(res) if r.T_world_cam is not None)
        R_ref, Q_ref = res[ref].T_world_cam[:3, :3], traj[ref][:3, :3]
        for i, r in enumerate(res):  # rotations relative to the first pose: frame-free
            if r.quality is TrackingQuality.GOOD:
                rel_est = R_ref.T @ r.T_world_cam[:3, :3]
                rel_true = Q_ref.T @ traj[i][:3, :3]
                assert np.rad2deg(rotation_angle(rel_est @ rel_true.T)) < 3.0, i
        assert slam.lost_events == slam.relocalisations
        assert res[-1].quality is TrackingQuality.GOOD
    finally:
        slam.close()
