"""The SLAM facade: images (and optionally a pose prediction) in, poses and the map out.

``Slam(camera, config).process(image, predicted_T_world_cam=None) -> TrackResult`` per frame,
``map_snapshot()`` on demand. The core sees only images, their stamps and the calibration; as
in tum_ardrone, a prediction from the filter (SLAM frame) replaces the motion model.

States (:mod:`monoexplore.slam.state`): INITIALISING until the two-view map exists, TRACKING,
LOST after ``lost_after_bad_frames`` bad frames. While lost, every frame tries relocalisation
(in the active map and in the earlier maps kept by the :class:`Atlas`); after
``reinit_after_lost_s`` it also runs a fresh two-view initialisation, and the first of the two
to succeed wins (a new map has a new ``map_id``: its own frame and scale).
"""

from __future__ import annotations

import numpy as np

from monoexplore.errors import SensorError
from monoexplore.geometry.camera import CameraModel
from monoexplore.geometry.transforms import invert_T as invert
from monoexplore.messages import Image
from monoexplore.slam.atlas import Atlas, MapSlot
from monoexplore.slam.ba_worker import ProcessBundleAdjuster
from monoexplore.slam.config import SlamConfig
from monoexplore.slam.initializer import InitialMap, TwoViewInitialiser
from monoexplore.slam.keyframe_policy import need_keyframe
from monoexplore.slam.map import SlamMap, TrackingView
from monoexplore.slam.mapper import MappingCore, keyframe_from_frame
from monoexplore.slam.mapping_thread import MappingThread
from monoexplore.slam.motion import image_shift, predict_pose, rotation_from_shift
from monoexplore.slam.pyramid import (
    Frame,
    Undistorter,
    brighten,
    make_frame,
    small_blurry_image,
    to_grey,
)
from monoexplore.slam.relocaliser import Relocaliser
from monoexplore.slam.se3 import rotation_angle
from monoexplore.slam.state import Outcome, classify_quality, transition
from monoexplore.slam.tracker import Tracker, TrackOutcome
from monoexplore.slam.types import MapSnapshot, SlamEvent, SlamState, TrackingQuality, TrackResult
from monoexplore.worker_process import kill_now

_LOST = TrackingQuality.LOST


def check_prediction(T: np.ndarray | None) -> np.ndarray | None:
    """A predicted ``T_world_cam`` validated and turned into ``T_cw``; SensorError if bad."""
    if T is None:
        return None
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise SensorError(f"predicted_T_world_cam must be a finite 4x4 matrix, got {T.shape}")
    if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-3):
        raise SensorError("predicted_T_world_cam has no valid rotation")
    return invert(T)


class Slam:
    def __init__(self, camera: CameraModel, config: SlamConfig | None = None,
                 inline_mapper: bool = False) -> None:
        self.config = config or SlamConfig()
        self.undistort = Undistorter(camera)
        self.camera = self.undistort.pinhole
        self.inline_mapper = inline_mapper
        self.tracker = Tracker(self.camera, self.config)
        self.relocaliser = Relocaliser(self.camera, self.config)
        self.initialiser = TwoViewInitialiser(self.camera, self.config)
        self.atlas = Atlas(self.camera, self.config)
        self.lost_events = self.relocalisations = self.reinitialisations = 0
        use_worker = not inline_mapper and self.config.ba_worker_process
        self._ba = ProcessBundleAdjuster() if use_worker else None
        self._mapper: MappingThread | None = None
        self._finishing: dict[int, MappingThread] = {}  # stopped, unwaited: by id(core)
        self._last_stamp: int | None = None
        self.reset()

    def kill_ba_worker(self) -> bool:
        """SIGKILL the bundle-adjustment worker (issue 14 fault injection); False if there is
        none (adjusting in-process). The adjuster restarts it on its next problem."""
        return kill_now(None if self._ba is None else self._ba.pid)

    def worker_status(self) -> list[dict[str, object]]:
        """The bundle-adjustment worker's deaths and restarts (empty: no worker)."""
        return [] if self._ba is None else [self._ba.status()]

    # --- lifecycle ---
    def reset(self) -> None:
        """Drop every map and start over from initialisation (``map_id`` changes)."""
        self._switch(self.atlas.new_map(keep_old=False))
        self.state = SlamState.INITIALISING

    @property
    def map(self) -> SlamMap:
        assert self.atlas.active is not None
        return self.atlas.active.map

    @property
    def mapping(self) -> MappingCore:
        assert self.atlas.active is not None
        return self.atlas.active.core

    @property
    def map_id(self) -> int:
        assert self.atlas.active is not None
        return self.atlas.active.map_id

    def _switch(self, slot: MapSlot) -> None:
        """Run the mapper on ``slot`` (the atlas's active map) and restart the tracker state."""
        if self._mapper is not None:  # the old map's mapper ends on its own, unwaited
            self._mapper.stop(wait=False)
            self._finishing[id(self._mapper.core)] = self._mapper
        self._finishing = {k: m for k, m in self._finishing.items() if m.running}
        again = self._finishing.pop(id(slot.core), None)
        if again is not None:  # back on a map whose last mapper may still be ending: one
            again.join()  # mapper per map (rare: a relocalisation within its last step)
        self._mapper = MappingThread(slot.core, self.inline_mapper, self._ba)
        self.initialiser.reset()
        self._T: np.ndarray | None = None  # last good T_cw
        self._velocity = np.eye(4)
        self._sbi: np.ndarray | None = None  # small blurry image of the last good frame
        self._bad_frames = 0
        self._lost_since: int | None = None
        self._last_kf_stamp = -(10**18)

    def close(self) -> None:
        """Stop the mapping thread and the adjustment worker (also on ``with`` exit)."""
        if self._mapper is not None:
            self._mapper.stop()
        for m in self._finishing.values():
            m.join()
        self._finishing.clear()
        if self._ba is not None:
            self._ba.close()

    def __enter__(self) -> Slam:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_known_baseline(self, baseline: float | None) -> None:
        """A metric baseline for the next initialisation (e.g. from the altimeter)."""
        if baseline is not None and not (np.isfinite(baseline) and baseline > 0):
            raise SensorError(f"known baseline must be positive and finite, got {baseline}")
        self.initialiser.known_baseline = baseline

    def wait_for_mapper(self, timeout_s: float = 30.0) -> None:
        assert self._mapper is not None
        self._mapper.wait_idle(timeout_s)

    @property
    def mapping_backlog(self) -> int:
        """Keyframes handed to the mapper and not yet integrated (0 with the inline mapper)."""
        return 0 if self._mapper is None else self._mapper.queue_size

    def map_snapshot(self) -> MapSnapshot:
        return self.map.snapshot()

    # --- per frame ---
    def process(self, image: Image,
                predicted_T_world_cam: np.ndarray | None = None) -> TrackResult:
        """Track one frame; see :class:`TrackResult`. Raises :class:`SensorError` for an image
        of the wrong size/type, a non-monotonic stamp or a malformed prediction."""
        assert self._mapper is not None
        if self._mapper.error is not None:
            raise RuntimeError("the SLAM mapper thread failed") from self._mapper.error
        stamp = int(image.header.stamp_ns)
        grey = to_grey(image.data, self.camera.width, self.camera.height)
        T_pred = check_prediction(predicted_T_world_cam)
        if self._last_stamp is not None and stamp <= self._last_stamp:
            raise SensorError(f"image stamp {stamp} ns is not after the previous "
                              f"{self._last_stamp} ns")
        self._last_stamp = stamp
        if float(grey[::4, ::4].std()) < self.config.min_image_std:
            return self._rejected(stamp)
        grey = brighten(grey, self.config.exposure_target_mean, self.config.exposure_max_gain)
        with self._mapper.tracking():
            frame = make_frame(self.undistort(grey), stamp, self.config.pyramid_levels)
            if self.state is SlamState.INITIALISING:
                return self._initialise(frame)
            if self.state is SlamState.LOST:
                return self._recover(frame)
            return self._track(frame, T_pred)

    def _result(self, stamp: int, quality: TrackingQuality, outcome: Outcome, found: int = 0,
                attempted: int = 0, extra: tuple[SlamEvent, ...] = (),
                seen_xyz: np.ndarray | None = None) -> TrackResult:
        self.state, events = transition(self.state, outcome)
        self.lost_events += SlamEvent.LOST in events
        self.relocalisations += SlamEvent.RELOCALISED in events
        self.reinitialisations += SlamEvent.REINITIALISED in events
        if SlamEvent.LOST in events:
            self._lost_since = stamp
        T = None if self._T is None else invert(self._T)
        return TrackResult(stamp, T, quality, self.state, found, attempted, events + extra,
                           self.map.version, self.map_id, seen_xyz)

    def _rejected(self, stamp: int) -> TrackResult:
        rej = (SlamEvent.FRAME_REJECTED,)
        if self.state is SlamState.TRACKING:
            return self._result(stamp, _LOST, self._bad_frame(), extra=rej)
        initialising = self.state is SlamState.INITIALISING
        pending = Outcome.INIT_PENDING if initialising else Outcome.RELOC_FAIL
        return self._result(stamp, _LOST, pending, extra=rej)

    # --- initialisation ---
    def _initialise(self, frame: Frame) -> TrackResult:
        init = self.initialiser.step(frame)
        if init is None:
            return self._result(frame.stamp_ns, _LOST, Outcome.INIT_PENDING,
                                attempted=self.initialiser.n_tracks)
        return self._start_map(init, frame.stamp_ns, Outcome.INIT_DONE)

    def _start_map(self, init: InitialMap, stamp: int, outcome: Outcome) -> TrackResult:
        _, kf1 = self.mapping.create_initial_map(init)
        self._T, self._velocity, self._sbi = kf1.T_cw.copy(), np.eye(4), kf1.sbi
        self._last_kf_stamp = stamp
        n = self.map.n_points
        return self._result(stamp, TrackingQuality.GOOD, outcome, n, n)

    # --- tracking ---
    def _tracking_view(self) -> TrackingView:
        assert self.atlas.active is not None
        return self.atlas.active.view()

    def _small_image(self, frame: Frame) -> np.ndarray:
        c = self.config
        return small_blurry_image(frame.grey, c.sbi_size_px, c.sbi_blur_sigma_px)

    def _predict(self, sbi: np.ndarray) -> np.ndarray:
        assert self._T is not None
        c = self.config
        R_img = None
        if c.use_rotation_estimator and self._sbi is not None:
            shift, response = image_shift(self._sbi, sbi, c.sbi_size_px,
                                          (self.camera.width, self.camera.height))
            if response >= c.rotation_estimator_min_response:
                R_img = rotation_from_shift(shift, self.camera.fx, self.camera.fy)
        return predict_pose(self._T, self._velocity, c.motion_decay, R_img)

    def _bad_frame(self) -> Outcome:
        self._bad_frames += 1
        self._velocity = np.eye(4)
        lost = self._bad_frames >= self.config.lost_after_bad_frames
        return Outcome.LOSS if lost else Outcome.BAD

    def _judge(self, out: TrackOutcome, T_pred: np.ndarray | None) -> TrackingQuality:
        c = self.config
        q = classify_quality(out.n_found, out.n_attempted, c.quality_lost, c.quality_good,
                             c.min_tracked_good, c.min_tracked_poor)
        if T_pred is not None:  # tum_ardrone: disagreeing with the filter means bad tracking
            dR = out.T_cw[:3, :3] @ T_pred[:3, :3].T
            if rotation_angle(dR) > np.deg2rad(c.max_prediction_disagreement_deg):
                q = _LOST
        return q

    def _track(self, frame: Frame, T_ext: np.ndarray | None) -> TrackResult:
        view = self._tracking_view()
        sbi = self._small_image(frame)
        out = self.tracker.track(frame, view, T_ext if T_ext is not None else self._predict(sbi))
        self.map.record_tracking(out.attempted_pid, out.found_pid)
        q = self._judge(out, T_ext)
        if q is _LOST:
            return self._result(frame.stamp_ns, q, self._bad_frame(), out.n_found,
                                out.n_attempted)
        if self._bad_frames == 0:
            self._velocity = out.T_cw @ invert(self._T)
        self._T, self._sbi, self._bad_frames = out.T_cw.copy(), sbi, 0
        added = q is TrackingQuality.GOOD and self._maybe_keyframe(frame, out)
        return self._result(frame.stamp_ns, q, Outcome.TRACKED, out.n_found, out.n_attempted,
                            (SlamEvent.KEYFRAME_ADDED,) if added else (), out.found_xyz)

    def _maybe_keyframe(self, frame: Frame, out: TrackOutcome) -> bool:
        """The keyframe rule (policy + good tracking + interval + mapper back-pressure)."""
        c = self.config
        assert self._mapper is not None
        if frame.stamp_ns - self._last_kf_stamp < c.kf_min_interval_s * 1e9:
            return False
        if self._mapper.queue_size >= c.mapper_queue_max:
            return False  # back-pressure: the mapper is still busy
        if len(self.map.keyframes) >= c.max_keyframes:
            return False
        view = self._tracking_view()
        xyz = view.xyz[np.searchsorted(view.ids, out.found_pid)]
        depth = xyz @ out.T_cw[2, :3] + out.T_cw[2, 3]
        mean_depth = float(np.median(depth[depth > 0])) if np.any(depth > 0) else 1.0
        poses = np.array(list(view.kf_poses.values()))
        if not need_keyframe(c.keyframe_policy, out.T_cw, poses, mean_depth,
                             c.kf_min_distance_depth_frac, c.kf_orientation_window_deg):
            return False
        kf = keyframe_from_frame(self.map.new_keyframe_id(), frame, out.T_cw, c)
        kf.add_observations(out.found_pid, out.found_px, out.found_level)
        kf.mean_depth = mean_depth
        self._last_kf_stamp = frame.stamp_ns
        self._mapper.submit(kf)
        return True

    # --- recovery ---
    def _recover(self, frame: Frame) -> TrackResult:
        """Relocalise in any kept map; after ``reinit_after_lost_s`` also try a new map."""
        assert self.atlas.active is not None
        slots = [self.atlas.active, *self.atlas.others()]
        views = [s.view() for s in slots]
        sbi = self._small_image(frame)
        for v, guess in self.relocaliser.guesses(frame, sbi, views):
            out = self.tracker.track(frame, views[v], guess)
            if self._judge(out, None) is TrackingQuality.GOOD:
                if slots[v] is not self.atlas.active:
                    self.atlas.activate(slots[v])
                    self._switch(slots[v])
                self._T, self._velocity, self._bad_frames = out.T_cw.copy(), np.eye(4), 0
                self._sbi = sbi
                self.initialiser.reset()
                return self._result(frame.stamp_ns, TrackingQuality.GOOD, Outcome.RELOC_OK,
                                    out.n_found, out.n_attempted)
        wait = self.config.reinit_after_lost_s
        since = self._lost_since if self._lost_since is not None else frame.stamp_ns
        if wait is not None and frame.stamp_ns - since >= wait * 1e9:
            init = self.initialiser.step(frame)
            if init is not None:
                baseline = self.initialiser.known_baseline
                self._switch(self.atlas.new_map(keep_old=True))
                self.initialiser.known_baseline = baseline
                return self._start_map(init, frame.stamp_ns, Outcome.REINIT_DONE)
        return self._result(frame.stamp_ns, _LOST, Outcome.RELOC_FAIL)
