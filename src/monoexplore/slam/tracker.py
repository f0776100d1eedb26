"""Per-frame tracking against the whole map (thesis §3.1.1, eq. 3.23; PTAM's tracker).

From a predicted pose: project every map point, warp its source-keyframe patch into the
current view (PTAM's affine warp), then a *coarse* stage (~50 points searched exhaustively at
a coarse pyramid level, robust pose update) and a *fine* stage (all visible points, sub-pixel
alignment near their re-projection, robust pose update). Quality = found / attempted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from monoexplore.slam.config import SlamConfig
from monoexplore.slam.features import grid_best
from monoexplore.slam.map import TrackingView
from monoexplore.slam.patch_search import (
    Templates,
    align,
    grid_search,
    sample,
    templates_from_samples,
    warped_template_coords,
)
from monoexplore.slam.pose_refine import refine_pose
from monoexplore.slam.pyramid import Frame, PinholeCamera
from monoexplore.slam.se3 import camera_centre


@dataclass(frozen=True)
class TrackOutcome:
    T_cw: np.ndarray
    attempted_pid: np.ndarray  # points searched in the fine stage
    found_pid: np.ndarray  # inliers of the final pose refinement
    found_px: np.ndarray  # (F, 2) level-0 measurements
    found_level: np.ndarray  # (F,) search level
    coarse_found: int
    found_xyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (F, 3) world

    @property
    def n_found(self) -> int:
        return len(self.found_pid)

    @property
    def n_attempted(self) -> int:
        return len(self.attempted_pid)

    @property
    def ratio(self) -> float:
        return self.n_found / self.n_attempted if self.n_attempted else 0.0


@dataclass(frozen=True)
class Visible:
    """Map points that project into the current image, with their patch warps."""

    idx: np.ndarray  # indices into the TrackingView arrays
    px: np.ndarray  # (N, 2) projection, level 0
    A0: np.ndarray  # (N, 2, 2) current level-0 offset -> source-keyframe level-0 offset
    log2_scale: np.ndarray  # (N,) log2 sqrt|det A0|
    natural_level: np.ndarray  # (N,) search level matching the source patch's scale


def warp_matrices(Pc: np.ndarray, Pk: np.ndarray, R_ck: np.ndarray, K: np.ndarray) -> np.ndarray:
    """PTAM's patch warp: d(source px)/d(current px) (N, 2, 2) for a patch facing the source
    keyframe. ``Pc``/``Pk`` the point in current/source camera frames, ``R_ck`` (N, 3, 3)."""
    fx, fy = K[0, 0], K[1, 1]
    zc = Pc[:, 2]
    J = np.zeros((len(Pc), 2, 3))
    J[:, 0, 0], J[:, 0, 2] = fx / zc, -fx * Pc[:, 0] / zc**2
    J[:, 1, 1], J[:, 1, 2] = fy / zc, -fy * Pc[:, 1] / zc**2
    step = np.zeros((len(Pc), 3, 2))  # one source pixel right/down at the point's depth
    step[:, 0, 0], step[:, 1, 1] = Pk[:, 2] / fx, Pk[:, 2] / fy
    M = J @ R_ck @ step
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    inv = np.empty_like(M)
    inv[:, 0, 0], inv[:, 1, 1] = M[:, 1, 1] / det, M[:, 0, 0] / det
    inv[:, 0, 1], inv[:, 1, 0] = -M[:, 0, 1] / det, -M[:, 1, 0] / det
    return inv


class Tracker:
    def __init__(self, camera: PinholeCamera, config: SlamConfig) -> None:
        self.cam = camera
        self.cfg = config

    # --- geometry ---
    def visible(self, view: TrackingView, T_cw: np.ndarray, n_levels: int) -> Visible:
        c = self.cfg
        Pc = view.xyz @ T_cw[:3, :3].T + T_cw[:3, 3]
        front = (Pc[:, 2] > 1e-6) & (view.src_P[:, 2] > 1e-6)
        px = np.full((len(Pc), 2), -1e9)
        px[front] = self.cam.project(Pc[front])
        idx = np.flatnonzero(front & self.cam.in_image(px, c.patch_size_px))
        a = view.xyz[idx] - view.src_C[idx]
        b = view.xyz[idx] - camera_centre(T_cw)
        cos = (a * b).sum(1) / np.maximum(np.sqrt((a * a).sum(1) * (b * b).sum(1)), 1e-12)
        idx = idx[cos >= np.cos(np.deg2rad(c.max_view_angle_deg))]
        R_ck = T_cw[:3, :3] @ np.transpose(view.src_R[idx], (0, 2, 1))
        A0 = warp_matrices(Pc[idx], view.src_P[idx], R_ck, self.cam.K)
        det = A0[:, 0, 0] * A0[:, 1, 1] - A0[:, 0, 1] * A0[:, 1, 0]
        log2s = 0.5 * np.log2(np.maximum(np.abs(det), 1e-12))
        nat = np.clip(np.round(view.source_level[idx] - log2s), 0, n_levels - 1).astype(int)
        sane = np.abs(log2s) < 1.5  # scale change below ~3x
        return Visible(idx[sane], px[idx][sane], A0[sane], log2s[sane], nat[sane])

    def templates(self, view: TrackingView, vis: Visible, sel: np.ndarray,
                  search_level: np.ndarray, n_levels: int) -> Templates:
        """Warped source patches for the points ``sel`` (indices into ``vis``): the source
        keyframe level whose pixel size matches a search-level pixel, one remap per keyframe."""
        size = self.cfg.patch_size_px
        tpl_level = np.clip(np.round(search_level + vis.log2_scale[sel]), 0, n_levels - 1)
        tpl_level = tpl_level.astype(int)
        A = vis.A0[sel] * (2.0 ** (search_level - tpl_level))[:, None, None]
        ext = np.zeros((len(sel), (size + 2) ** 2), np.float32)
        kf_of = view.source_kf[vis.idx[sel]]
        src_px = view.source_px[vis.idx[sel]]
        centre = np.empty((len(sel), 2))
        groups = [(int(kid), np.flatnonzero(kf_of == kid)) for kid in np.unique(kf_of)]
        for kid, g in groups:  # each point's centre in its keyframe's mosaic ...
            centre[g] = view.keyframes[kid].mosaic.to_mosaic(src_px[g], tpl_level[g])
        coords = warped_template_coords(centre, A, size)  # ... its warped patch, all at once
        for kid, g in groups:  # one remap per keyframe
            ext[g] = sample(view.keyframes[kid].mosaic.image, coords[g])
        return templates_from_samples(ext, size)

    # --- stages ---
    def _measure(self, frame: Frame, tpl: Templates, start_px: np.ndarray, level: np.ndarray,
                 radius: int, max_shift: float) -> tuple[np.ndarray, np.ndarray]:
        """Search each template at its level around ``start_px`` (level 0); (px, found)."""
        m = frame.mosaic
        start = m.to_mosaic(start_px, level)
        lo, hi = m.bounds(level)
        if radius > 0:
            start, _ = grid_search(m.image, tpl, start, radius, lo, hi)
        pos, score, ok = align(m.image, tpl, start, lo, hi, max_shift=max_shift)
        return m.from_mosaic(pos, level), ok & (score >= self.cfg.min_ncc)

    def _refine(self, T_cw: np.ndarray, X: np.ndarray, z: np.ndarray, level: np.ndarray,
                rotation_only: bool = False):
        c = self.cfg
        return refine_pose(T_cw, X, z, 2.0**level, self.cam.K, c.tukey_c, c.min_sigma_px,
                           3.0, c.irls_iterations, rotation_only=rotation_only)

    def coarse_stage(self, frame: Frame, view: TrackingView, vis: Visible,
                     T_cw: np.ndarray) -> tuple[np.ndarray, int]:
        c = self.cfg
        n_levels = len(frame.levels)
        score = vis.natural_level + (np.arange(len(vis.idx)) * 0.618034) % 1.0
        cell = max(self.cam.width, self.cam.height) // 16
        sel = grid_best(vis.px, score.astype(float), cell, c.coarse_points)
        if len(sel) < c.coarse_min_points:
            return T_cw, 0
        level = np.maximum(vis.natural_level[sel], c.coarse_level)
        tpl = self.templates(view, vis, sel, level, n_levels)
        px, found = self._measure(frame, tpl, vis.px[sel], level, c.coarse_search_radius_px, 3.0)
        if found.sum() < c.coarse_min_points:
            return T_cw, int(found.sum())
        # few coarse points pin down where the camera looks, not where it is
        few = found.sum() < c.coarse_full_pose_points
        fit = self._refine(T_cw, view.xyz[vis.idx[sel][found]], px[found], level[found], few)
        if fit.inliers.sum() < c.coarse_min_points:
            return T_cw, int(fit.inliers.sum())
        return fit.T_cw, int(fit.inliers.sum())

    def fine_stage(self, frame: Frame, view: TrackingView, T_cw: np.ndarray) -> TrackOutcome:
        c = self.cfg
        n_levels = len(frame.levels)
        vis = self.visible(view, T_cw, n_levels)
        rng_score = (np.arange(len(vis.idx)) * 0.618034) % 1.0  # deterministic tie-break
        sel = grid_best(vis.px, rng_score, c.feature_cell_px, c.fine_max_points)
        level = vis.natural_level[sel]
        tpl = self.templates(view, vis, sel, level, n_levels)
        px, found = self._measure(frame, tpl, vis.px[sel], level, 0, 4.0)
        pid = view.ids[vis.idx[sel]]
        empty = np.zeros(0, np.int64)
        if found.sum() < 6:
            return TrackOutcome(T_cw, pid, empty, np.zeros((0, 2)), empty, 0, np.zeros((0, 3)))
        X = view.xyz[vis.idx[sel]]
        f = np.flatnonzero(found)
        fit = self._refine(T_cw, X[f], px[f], level[f])
        # second pass: search the misses again from their re-projection with the new pose
        miss = np.flatnonzero(~found)
        if len(miss) and fit.inliers.sum() >= 6:
            Pc = X[miss] @ fit.T_cw[:3, :3].T + fit.T_cw[:3, 3]
            ok = Pc[:, 2] > 1e-6
            miss, Pc = miss[ok], Pc[ok]
            px2, found2 = self._measure(frame, tpl.subset(miss), self.cam.project(Pc),
                                        level[miss], 0, 2.0)
            px[miss], found[miss] = px2, found2
            if found2.any():
                f = np.flatnonzero(found)
                fit = self._refine(fit.T_cw, X[f], px[f], level[f])
        inl = f[fit.inliers]
        return TrackOutcome(fit.T_cw, pid, pid[inl], px[inl], level[inl], 0, X[inl])

    def track(self, frame: Frame, view: TrackingView, T_pred: np.ndarray,
              coarse: bool = True) -> TrackOutcome:
        T = T_pred
        n_coarse = 0
        if coarse:
            vis = self.visible(view, T_pred, len(frame.levels))
            T, n_coarse = self.coarse_stage(frame, view, vis, T_pred)
        out = self.fine_stage(frame, view, T)
        return TrackOutcome(out.T_cw, out.attempted_pid, out.found_pid, out.found_px,
                            out.found_level, n_coarse, out.found_xyz)
