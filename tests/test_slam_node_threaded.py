"""Issue 15: on a wall clock the SLAM tracks in a thread of its own (the thesis's tracking
thread) and the mission's loop never waits on it; lockstep (the simulator) tracks inside the
frame's publish. A SLAM stand-in whose frames block until the test releases them shows it."""

from __future__ import annotations

import threading

import numpy as np

from monoexplore.bus import Bus
from monoexplore.clock import SimClock
from monoexplore.messages import Event, Header, Image, SlamReport
from monoexplore.mission.nodes import SLAM_RESET, SlamNode
from monoexplore.mission.topics import mission_registry
from monoexplore.slam import SlamState, TrackResult
from monoexplore.slam.types import TrackingQuality


class _BlockingSlam:
    """Each frame waits on ``gate`` (the first map's creation, a relocalisation)."""

    def __init__(self) -> None:
        self.gate = threading.Event()
        self.inside = threading.Event()
        self.frames: list[int] = []
        self.resets = 0
        self.mapping_backlog = 0

    def process(self, img: Image) -> TrackResult:
        self.inside.set()
        self.gate.wait(30)
        self.frames.append(img.header.seq)
        return TrackResult(img.header.stamp_ns, np.eye(4), TrackingQuality.GOOD,
                           SlamState.TRACKING, 100, 120, map_version=-1)  # no map to send

    def reset(self) -> None:
        self.resets += 1


def _bus() -> tuple[Bus, list[Event]]:
    bus = Bus(SimClock(), mission_registry())
    statuses: list[SlamReport] = []
    bus.subscribe("/slam/status", statuses.append)
    return bus, statuses


def _image(seq: int) -> Image:
    return Image(Header(seq, seq * 33_000_000, "camera"), np.zeros((4, 4), np.uint8))


def test_the_loop_never_waits_for_the_tracker_and_gets_its_output_at_a_tick():
    bus, statuses = _bus()
    slam = _BlockingSlam()
    node = SlamNode(bus, slam, 10**9, threaded=True)  # type: ignore[arg-type]
    try:
        bus.publish("/drone/image", _image(1))  # returns at once: the tracker has it
        assert slam.inside.wait(10)
        for k in (2, 3, 4):  # frames while it is busy: only the newest is kept
            bus.publish("/drone/image", _image(k))
        node.drain()
        assert statuses == []  # nothing tracked yet, and the loop went on
        slam.gate.set()
        for _ in range(500):
            if len(slam.frames) == 2:
                break
            threading.Event().wait(0.01)  # a 10 ms pause
        assert slam.frames == [1, 4] and node.skipped_frames == 2
        assert statuses == []  # published only by the loop's drain, never from the thread
        node.drain()
        assert [s.header.stamp_ns for s in statuses] == [33_000_000, 4 * 33_000_000]
    finally:
        slam.gate.set()
        node.close()


def test_a_reset_is_done_by_the_tracker_thread_not_the_loop():
    bus, _ = _bus()
    slam = _BlockingSlam()
    slam.gate.set()
    node = SlamNode(bus, slam, 10**9, threaded=True)  # type: ignore[arg-type]
    try:
        bus.publish("/events", Event(Header(0, 0, "map"), SLAM_RESET, {}))
        for _ in range(500):
            if slam.resets:
                break
            threading.Event().wait(0.01)  # a 10 ms pause
        assert slam.resets == 1
    finally:
        node.close()
    assert node._thread is None


def test_lockstep_tracks_inside_the_frames_publish():
    bus, statuses = _bus()
    slam = _BlockingSlam()
    slam.gate.set()
    node = SlamNode(bus, slam, 10**9)  # type: ignore[arg-type]
    bus.publish("/drone/image", _image(1))
    assert slam.frames == [1] and len(statuses) == 1  # at once, no drain needed
    bus.publish("/events", Event(Header(0, 0, "map"), SLAM_RESET, {}))
    assert slam.resets == 1
    node.close()  # nothing to stop
