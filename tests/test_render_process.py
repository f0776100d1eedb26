"""ProcessRenderer: the worker process renders the same frames as the in-process renderer, in
order, pipelined through the sensor suite; failures become clear errors (sim.render_process)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from monoexplore.errors import MonoexploreError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.geometry.transforms import camera_pose_world
from monoexplore.messages import FlightState, Image
from monoexplore.sim.fake_scene import FakeScene
from monoexplore.sim.render import MujocoRenderer
from monoexplore.sim.render_process import (
    FrameLost,
    ProcessRenderer,
    RenderSpec,
    RenderWorkerError,
)
from monoexplore.sim.scene import RoomScene
from monoexplore.sim.sensors import SensorConfig, SensorSuite
from monoexplore.sim.vehicle import VehicleState
from monoexplore.world import load_room

CAM = ardrone_front_camera()
ROOM = load_room("airlab")


def poses(n: int) -> list[np.ndarray]:
    return [camera_pose_world(np.array([0.2 * k, 0.1 * k, 1.0]), 0.0, 0.0, 0.4 * k)
            for k in range(n)]


@pytest.fixture(scope="module")
def worker():
    with ProcessRenderer(RenderSpec(ROOM, CAM, seed=7), slots=4) as r:
        yield r


def test_worker_frames_equal_in_process_frames_in_order():
    ps = poses(9)
    with MujocoRenderer(RoomScene(ROOM), CAM, seed=7) as local:
        expected = [local.render(T) for T in ps]
    with ProcessRenderer(RenderSpec(ROOM, CAM, seed=7), slots=3) as r:
        # more submitted than slots: the ring frees the oldest frames, still readable later
        tickets = [r.submit(T) for T in ps[:6]]
        got = [r.result(t) for t in tickets] + [r.render(T) for T in ps[6:]]
    for a, b in zip(got, expected, strict=True):
        assert a.shape == (CAM.height, CAM.width, 3) and a.dtype == np.uint8
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(got[0], got[1])  # the poses differ, so must the frames


def test_tickets_are_read_once_and_must_exist(worker):
    t = worker.submit(poses(1)[0])
    worker.result(t)
    with pytest.raises(MonoexploreError, match="already read"):
        worker.result(t)
    with pytest.raises(MonoexploreError, match="unknown render ticket"):
        worker.result(t + 100)


def test_bad_pose_is_refused_before_it_reaches_the_worker(worker):
    T = poses(1)[0]
    T[0, 3] = np.nan
    with pytest.raises(MonoexploreError, match="finite 4x4"):
        worker.submit(T)
    assert worker.render(poses(1)[0]).shape == (CAM.height, CAM.width, 3)  # still serving


def test_worker_error_and_death_are_render_worker_errors():
    r = ProcessRenderer(RenderSpec(ROOM, CAM), slots=2)
    try:
        bad = np.eye(4)
        bad[:3, :3] *= 2.0  # finite but not a rotation: the worker's renderer refuses it
        with pytest.raises(RenderWorkerError, match="not a rotation"):
            r.render(bad)
    finally:
        r.close()
    r = ProcessRenderer(RenderSpec(ROOM, CAM), slots=2, max_restarts=0)
    r._proc.kill()  # type: ignore[union-attr]
    r._proc.wait()  # type: ignore[union-attr]
    with pytest.raises(FrameLost):  # no restart allowed: the camera is dead
        r.render(poses(1)[0])
    with pytest.raises(FrameLost):
        r.render(poses(1)[0])
    assert r.status() == {"worker": "render", "deaths": 1, "restarts": 0, "camera_dead": True}
    r.close()
    r.close()  # idempotent
    with pytest.raises(RenderWorkerError, match="closed"):
        r.submit(poses(1)[0])


def test_a_killed_worker_is_restarted_and_only_its_frames_are_lost():
    """Issue 14: the render worker killed mid-flight. The frames it had accepted and not
    delivered are lost (the camera dropped them); a new worker renders the next ones, the
    same as before."""
    ps = poses(4)
    with MujocoRenderer(RoomScene(ROOM), CAM, seed=7) as local:
        expected = local.render(ps[3])
    with ProcessRenderer(RenderSpec(ROOM, CAM, seed=7), slots=4) as r:
        t0 = r.submit(ps[0])
        r.result(t0)
        t1, t2 = r.submit(ps[1]), r.submit(ps[2])
        first = r.pid
        r._proc.kill()  # type: ignore[union-attr]
        r._proc.wait()  # type: ignore[union-attr]
        t3 = r.submit(ps[3])  # the dead worker is found; a new one takes this frame
        assert r.pid not in (None, first)
        assert r.status() == {"worker": "render", "deaths": 1, "restarts": 1,
                              "camera_dead": False}
        got = r.result(t3)
        for t in (t1, t2):
            with pytest.raises(FrameLost):
                r.result(t)
    assert got.shape == expected.shape  # a fresh worker's noise sequence starts again
    assert np.abs(got.astype(int) - expected.astype(int)).mean() < 8.0


def test_the_sensor_suite_drops_the_frames_a_dead_worker_lost(worker):
    class Losing:
        """A pipelined renderer that loses every second frame."""

        def __init__(self) -> None:
            self.n = 0

        def submit(self, T):
            self.n += 1
            return self.n

        def result(self, ticket):
            if ticket % 2:
                raise FrameLost(f"frame {ticket} lost")
            return np.zeros((CAM.height, CAM.width, 3), np.uint8)

    sensors = SensorSuite(SensorConfig(camera_drop_prob=0.0), FakeScene(), Losing(), CAM,
                          0.005, seed=3)
    s, out = VehicleState(x=0.0, y=0.0, z=1.0), []
    for k in range(1, 201):  # 1 s at 200 Hz
        sensors.capture(k * 5_000_000, s, FlightState.HOVERING, 80.0)
        out += [m for m in sensors.deliver(k * 5_000_000) if isinstance(m, Image)]
    seqs = [m.header.seq for m in out]
    assert out and all(q % 2 == 1 for q in seqs)  # tickets 2, 4, ... = frames 1, 3, ...


def test_sensor_suite_pipelines_a_worker_and_delivers_the_same_images(worker):
    def run(renderer) -> list[Image]:
        sensors = SensorSuite(SensorConfig(camera_drop_prob=0.2), FakeScene(), renderer, CAM,
                              0.005, seed=3)
        s, out = VehicleState(x=0.0, y=0.0, z=1.0), []
        for k in range(1, 121):  # 0.6 s at 200 Hz
            s = dataclasses.replace(s, x=0.01 * k, yaw=0.02 * k)
            sensors.capture(k * 5_000_000, s, FlightState.HOVERING, 80.0)
            out += [m for m in sensors.deliver(k * 5_000_000) if isinstance(m, Image)]
        return out

    with ProcessRenderer(RenderSpec(ROOM, CAM, seed=5), slots=8) as piped:
        a = run(piped)
    with MujocoRenderer(RoomScene(ROOM), CAM, seed=5) as local:
        b = run(local)
    assert len(a) == len(b) > 5
    for x, y in zip(a, b, strict=True):
        assert x.header == y.header
        np.testing.assert_array_equal(x.data, y.data)
