"""Everything between a SLAM frame and the EKF: the vision state machine, the SLAM->map
alignment, the scale pairs and map rescaling. Runs on the *committed* filter only, so every
SLAM pose is handled at its capture time, in order.

Vision states and what moves them (explicit table, :data:`TRANSITIONS`): a frame is *fusable*
after ``slam_good_frames`` consecutive GOOD frames whose roll/pitch agree with the filter
within ``slam_max_rp_disagreement_rad`` (tum_ardrone's rules); a new ``map_id`` means a new
SLAM frame and scale, so the alignment starts over.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from monoexplore.fusion.alignment import (
    Similarity,
    align_rotation,
    align_translation,
    body_pose_from_camera,
    camera_pose_from_state,
)
from monoexplore.fusion.config import Fixpoint, FusionConfig
from monoexplore.fusion.core import FilterCore, wrap
from monoexplore.fusion.delay import CommandHistory
from monoexplore.fusion.scale import ScaleEstimate, ScaleEstimator, ScalePair, weighted
from monoexplore.fusion.types import FusionEvent, S, SlamObservation, TrackingQuality
from monoexplore.geometry.transforms import body_cam_rotation

log = logging.getLogger("monoexplore.fusion")

EventList = list[tuple[FusionEvent, dict[str, Any]]]


class VisionState(enum.Enum):
    UNALIGNED = "unaligned"  # no SLAM->map transform for the current SLAM map yet
    FUSING = "fusing"
    LOST = "lost"  # aligned, but the last frame was not fusable: dead reckoning


class VisionInput(enum.Enum):
    GOOD_FRAME = "good_frame"
    BAD_FRAME = "bad_frame"  # not fusable, or no frame within the stream timeout
    ALIGNED = "aligned"
    MAP_RESET = "map_reset"


_V, _I, _E = VisionState, VisionInput, FusionEvent
TRANSITIONS: Mapping[tuple[VisionState, VisionInput], tuple[VisionState, tuple[FusionEvent, ...]]]
TRANSITIONS = MappingProxyType({
    (_V.UNALIGNED, _I.GOOD_FRAME): (_V.UNALIGNED, ()),
    (_V.UNALIGNED, _I.BAD_FRAME): (_V.UNALIGNED, ()),
    (_V.UNALIGNED, _I.ALIGNED): (_V.FUSING, (_E.ALIGNED,)),
    (_V.UNALIGNED, _I.MAP_RESET): (_V.UNALIGNED, ()),
    (_V.FUSING, _I.GOOD_FRAME): (_V.FUSING, ()),
    (_V.FUSING, _I.BAD_FRAME): (_V.LOST, (_E.VISION_LOST, _E.DEAD_RECKONING)),
    (_V.FUSING, _I.MAP_RESET): (_V.UNALIGNED, (_E.MAP_RESET, _E.VISION_LOST, _E.DEAD_RECKONING)),
    (_V.LOST, _I.GOOD_FRAME): (_V.FUSING, (_E.VISION_REGAINED,)),
    (_V.LOST, _I.BAD_FRAME): (_V.LOST, ()),
    (_V.LOST, _I.MAP_RESET): (_V.UNALIGNED, (_E.MAP_RESET,)),
})


@dataclass(frozen=True)
class _Sample:
    """One fusable frame kept for the initial alignment."""

    t_ns: int
    T_map_cam: np.ndarray  # from the filter (dead reckoning)
    T_slam_cam: np.ndarray
    odometry: np.ndarray
    jumps: int


@dataclass(frozen=True)
class _Interval:
    """One end of a scale-pair interval (averaged over a few frames)."""

    t_ns: int
    p_slam: np.ndarray
    odometry: np.ndarray
    jumps_first: int
    jumps_last: int


class SlamLink:
    """Turns :class:`SlamObservation` s into EKF pose updates, alignment and rescale events."""

    def __init__(self, cfg: FusionConfig) -> None:
        self.cfg = cfg
        self.t_bc = np.asarray(cfg.t_body_cam_m, dtype=float)
        self.R_bc = body_cam_rotation(cfg.camera_pitch_down_rad)
        self.state = VisionState.UNALIGNED
        self.map_id: int | None = None
        self.tracking = TrackingQuality.LOST
        # (issue 11) the alignment of every SLAM map seen so far: relocalising back into a kept
        # map (the atlas) switches map_id back, and that map's frame and scale are unchanged
        self._aligned: dict[int, tuple[Similarity, ScaleEstimate | None, ScaleEstimator,
                                       np.ndarray | None]] = {}
        self._reset_map(None)

    def _reset_map(self, map_id: int | None) -> None:
        self.map_id = map_id
        self.sim: Similarity | None = None
        self.estimate: ScaleEstimate | None = None
        self.scale_estimator = ScaleEstimator(self.cfg.scale)
        self.init_point: np.ndarray | None = None
        self.last_pose: np.ndarray | None = None  # last GOOD SLAM body pose, map frame
        self._samples: list[_Sample] = []
        self._interval: _Interval | None = None
        self._recent: list[tuple[np.ndarray, np.ndarray, int]] = []
        self.streak = 0

    def _switch_map(self, map_id: int) -> EventList:
        """A new SLAM map id: keep the old map's alignment, start over -- or, for a map aligned
        before (relocalised back into it), take its alignment back at once."""
        events: EventList = []
        if self.map_id is not None and self.sim is not None:
            self._aligned[self.map_id] = (self.sim, self.estimate, self.scale_estimator,
                                          self.init_point)
        known = self._aligned.get(map_id)
        if self.map_id is not None:
            events += self._step(VisionInput.MAP_RESET, {"map_id": map_id,
                                                         "known_map": known is not None})
        self._reset_map(map_id)
        if known is not None:
            self.sim, self.estimate, self.scale_estimator, self.init_point = known
            events += self._step(VisionInput.ALIGNED, {**self._scale_detail(), "restored": True})
        return events

    def _step(self, inp: VisionInput, detail: dict[str, Any] | None = None) -> EventList:
        self.state, names = TRANSITIONS[(self.state, inp)]
        return [(name, dict(detail or {})) for name in names]

    # --- per frame ----------------------------------------------------------------------------

    def process(self, t_ns: int, obs: SlamObservation, core: FilterCore,
                commands: CommandHistory) -> EventList:
        """Handle one frame at capture time ``t_ns`` (``core`` is predicted to it)."""
        events: EventList = []
        if obs.map_id != self.map_id:
            events += self._switch_map(obs.map_id)
        core.predict_to(t_ns, commands)
        self.tracking = obs.quality
        T = np.asarray(obs.T_slam_cam, dtype=float)
        good = obs.quality is TrackingQuality.GOOD
        pose = None
        if good and self.sim is not None:
            pose = body_pose_from_camera(self.sim.camera_in_map(T), self.t_bc, self.R_bc)
            good = self._plausible(pose, core)
            self.last_pose = pose if good else self.last_pose
        if not good:
            return events + self.lose_frame()
        self.streak += 1
        if self.streak < self.cfg.slam_good_frames:  # not yet trusted: still not fusing
            return events + self._step(VisionInput.BAD_FRAME)
        if self.sim is None:
            if not self._try_align(t_ns, T, core):
                return events + self._step(VisionInput.GOOD_FRAME)
            pose = body_pose_from_camera(self.sim.camera_in_map(T), self.t_bc, self.R_bc)
            events += self._step(VisionInput.ALIGNED, self._scale_detail())
        else:
            events += self._step(VisionInput.GOOD_FRAME)
        if self.estimate is not None and self.estimate.relative_std <= (
                self.cfg.fuse_max_scale_std):
            core.apply_pose(t_ns, pose, commands)
            core.slam_active = True
        return events + self._scale_interval(t_ns, T, core)

    def lose_frame(self) -> EventList:
        """A frame that cannot be fused (or a silent camera): dead reckoning from here."""
        self.streak = 0
        self._interval = None
        self._recent = []
        return self._step(VisionInput.BAD_FRAME)

    def _plausible(self, pose: np.ndarray, core: FilterCore) -> bool:
        lim = self.cfg.slam_max_rp_disagreement_rad
        d_roll = abs(wrap(pose[3] - core.x[S.ROLL]))
        d_pitch = abs(wrap(pose[4] - core.x[S.PITCH]))
        if d_roll > lim or d_pitch > lim:
            log.warning("SLAM pose rejected: roll/pitch disagree with the filter by %.1f/%.1f deg",
                        np.degrees(d_roll), np.degrees(d_pitch))
            return False
        return True

    # --- alignment ----------------------------------------------------------------------------

    def _try_align(self, t_ns: int, T: np.ndarray, core: FilterCore) -> bool:
        """Collect a frame; align once the (scale-weighted) metric motion since the first
        frames is long enough -- ``align_min_baseline_m`` of climb, with tum_ardrone's
        weights, since the altimeter is what fixes the scale."""
        x, sc = core.x, self.cfg.scale
        T_map_cam = camera_pose_from_state(x[S.ROLL], x[S.PITCH], x[S.YAW], x[0:3], self.t_bc,
                                           self.R_bc)
        self._samples.append(_Sample(t_ns, T_map_cam, T, core.odometry.copy(), core.jump_count))
        horizon = t_ns - int(sc.align_window_s * 1e9)
        self._samples = [s for s in self._samples if s.t_ns >= horizon]
        k = sc.pair_smoothing_frames
        if len(self._samples) < 2 * k:
            return False
        first, last = self._samples[:k], self._samples[-k:]
        metric = np.mean([s.odometry for s in last], axis=0) - np.mean(
            [s.odometry for s in first], axis=0)
        z_valid = last[-1].jumps == first[0].jumps
        if not z_valid:
            metric[2] = 0.0
        if np.linalg.norm(weighted(metric, sc)) < sc.align_min_baseline_m * sc.z_weight:
            return False
        R = align_rotation([s.T_map_cam[:3, :3] for s in self._samples],
                           [s.T_slam_cam[:3, :3] for s in self._samples])
        slam = R @ (np.mean([s.T_slam_cam[:3, 3] for s in last], axis=0)
                    - np.mean([s.T_slam_cam[:3, 3] for s in first], axis=0))
        self.scale_estimator.add(ScalePair(slam, metric), z_valid)
        est = self.scale_estimator.estimate()
        if est is None:
            return False
        self.estimate = est
        t = align_translation([s.T_map_cam[:3, 3] for s in last],  # pin the present
                              [s.T_slam_cam[:3, 3] for s in last], est.scale, R)
        self.sim = Similarity(est.scale, R, t)
        self.scale_estimator.initial_scale = est.scale
        self.init_point = first[0].T_map_cam[:3, 3].copy()
        self._samples = []
        return True

    # --- scale pairs and rescaling ------------------------------------------------------------

    def _scale_interval(self, t_ns: int, T: np.ndarray, core: FilterCore) -> EventList:
        """Close a 2-3 s interval into a scale pair; rescale the map if the estimate moved.

        Interval ends are averages over the last ``pair_smoothing_frames`` fused frames (SLAM
        position and metric odometry alike), which divides the per-frame noise by sqrt(k)."""
        sc = self.cfg.scale
        self._recent.append((T[:3, 3].copy(), core.odometry.copy(), core.jump_count))
        if len(self._recent) < sc.pair_smoothing_frames:
            return []
        self._recent = self._recent[-sc.pair_smoothing_frames :]
        here = _Interval(t_ns, np.mean([r[0] for r in self._recent], axis=0),
                         np.mean([r[1] for r in self._recent], axis=0), self._recent[0][2],
                         self._recent[-1][2])
        iv = self._interval
        if iv is None or t_ns - iv.t_ns > sc.interval_max_s * 1e9:
            self._interval = here
            return []
        if t_ns - iv.t_ns < sc.interval_min_s * 1e9:
            return []
        self._interval = here
        assert self.sim is not None
        pair = ScalePair(self.sim.R @ (here.p_slam - iv.p_slam), here.odometry - iv.odometry)
        if not self.scale_estimator.add(pair, z_valid=here.jumps_last == iv.jumps_first):
            return []
        est = self.scale_estimator.estimate()
        if est is None:
            return []
        self.estimate = est
        ratio = est.scale / self.sim.scale
        if abs(ratio - 1.0) < sc.min_relative_change:
            return []
        if sc.fixpoint is Fixpoint.INIT_POSITION and self.init_point is not None:
            f = self.init_point
        else:
            f = self.sim.apply(T[:3, 3])
        old = self.sim.scale
        self.sim = self.sim.rescaled_about(est.scale, f)
        core.scale_about(f, ratio)
        detail = self._scale_detail()
        detail.update(old_scale=old, new_scale=est.scale, ratio=ratio,
                      fixed_point=[float(v) for v in f])
        return [(FusionEvent.RESCALE, detail)]

    def _scale_detail(self) -> dict[str, Any]:
        est = self.estimate
        if est is None:
            return {}
        return {"scale": est.scale, "accuracy": est.accuracy, "relative_std": est.relative_std,
                "inliers": est.inliers, "outliers": est.outliers}

    def relocate(self, old_xy: tuple[float, float], new_xy: tuple[float, float],
                 dyaw: float = 0.0) -> None:
        """The current map's alignment follows a relocated pose: turned by ``dyaw`` about
        ``old_xy`` and moved to ``new_xy`` (kept maps' alignments do not move)."""
        c, s_ = math.cos(dyaw), math.sin(dyaw)
        Rz = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        p_old = np.array([old_xy[0], old_xy[1], 0.0])
        p_new = np.array([new_xy[0], new_xy[1], 0.0])
        if self.sim is not None:
            self.sim = Similarity(self.sim.scale, Rz @ self.sim.R,
                                  Rz @ (self.sim.t - p_old) + p_new)
        if self.last_pose is not None:
            lp = self.last_pose.copy()
            lp[:3] = Rz @ (lp[:3] - p_old) + p_new
            lp[5] = wrap(float(lp[5]) + dyaw)
            self.last_pose = lp

    def shift_height(self, dz: float) -> None:
        if self.sim is not None:
            self.sim = self.sim.shifted(np.array([0.0, 0.0, dz]))
        if self.last_pose is not None:
            self.last_pose = self.last_pose + np.array([0.0, 0.0, dz, 0.0, 0.0, 0.0])
