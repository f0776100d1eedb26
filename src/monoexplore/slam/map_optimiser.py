"""Local and global bundle adjustment of the map (thesis eq. 3.22) and the outlier culling that
follows: gathers the problem from :class:`SlamMap`, runs :func:`bundle_adjust` without the
lock, writes the result back under it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from monoexplore.slam.bundle_adjust import BAProblem, BAResult, bundle_adjust
from monoexplore.slam.map import SlamMap
from monoexplore.slam.pose_refine import robust_scale


@dataclass(frozen=True)
class GlobalAdjustmentPolicy:
    """When the idle-time global adjustment is worth running (PTAM runs it after every
    keyframe until it converges; on this map a global adjustment right after the local one
    lowered the cost by a median 0.01 %, so a converged map waits for a few new keyframes)."""

    converged_rel_reduction: float = 1e-3  # a full run lowering the cost less: converged
    rerun_after_kf: int = 5  # once converged, run again after this many new keyframes
    max_nfev_per_round: int = 15  # evaluations per re-weighting round (3 rounds)

    def due(self, converged: bool, kf_since_global: int) -> bool:
        """Is a global adjustment pending after a new keyframe? Always while the map has not
        converged; once it has, only after ``rerun_after_kf`` new keyframes."""
        return not converged or kf_since_global >= self.rerun_after_kf

    def converged(self, stats: dict[str, float] | None) -> bool:
        """Did this (not aborted) global adjustment find the map already adjusted?"""
        if stats is None:
            return True
        c0, c1 = stats["cost_initial"], stats["cost_final"]
        return c0 <= 0.0 or (c0 - c1) <= self.converged_rel_reduction * c0


def gather_problem(smap: SlamMap, free_ids: list[int], K: np.ndarray,
                   anchor_id: int | None) -> tuple[BAProblem, list[int], np.ndarray] | None:
    """Problem over the points seen by ``free_ids``; keyframes outside the window that see
    them are fixed, as is ``anchor_id`` (the map's first keyframe). Returns the problem, the
    keyframe ids in problem order and the point ids, or None if there is nothing to adjust."""
    with smap.lock:
        kfs = smap.keyframes
        alive = smap.points.alive
        pts = np.unique(np.concatenate([kfs[k].obs_pid for k in free_ids] or [np.zeros(0, int)]))
        pts = pts[alive[pts] & (smap.points.n_obs[pts] >= 2)]
        if len(pts) == 0:
            return None
        order: list[int] = []
        cams, pidx, pxs, sig = [], [], [], []
        index = np.full(smap.points.n, -1)
        index[pts] = np.arange(len(pts))
        for kid, kf in kfs.items():
            m = index[kf.obs_pid] >= 0
            if not m.any():
                continue
            cams.append(np.full(int(m.sum()), len(order)))
            pidx.append(index[kf.obs_pid[m]])
            pxs.append(kf.obs_px[m])
            sig.append(2.0 ** kf.obs_level[m])
            order.append(kid)
        poses = np.array([kfs[k].T_cw for k in order])
        xyz = smap.points.xyz[pts].copy()
    fixed = np.array([(k not in free_ids) or (k == anchor_id) for k in order])
    if fixed.all():
        return None
    if not fixed.any():
        fixed[int(np.argmin(order))] = True
    pb = BAProblem(poses, fixed, xyz, np.concatenate(cams), np.concatenate(pidx),
                   np.concatenate(pxs), np.concatenate(sig), K)
    return pb, order, pts


def adjust(smap: SlamMap, free_ids: list[int], K: np.ndarray, anchor_id: int | None,
           robust_c: float, max_nfev: int,
           should_abort: Callable[[], bool] | None = None,
           pause: Callable[[], None] | None = None,
           runner: Callable[..., BAResult] = bundle_adjust) -> dict[str, float] | None:
    """Run one adjustment and write it back; observations beyond the robust cut are removed,
    and points left with fewer than two observations are culled. Returns statistics.
    ``runner`` does the adjustment (:func:`bundle_adjust`, or the same in a worker process)."""
    got = gather_problem(smap, free_ids, K, anchor_id)
    if got is None:
        return None
    pb, order, pts = got
    res = runner(pb, robust_c, max_nfev, should_abort, pause=pause)
    poses = {k: res.poses[i] for i, k in enumerate(order) if not pb.fixed[i]}
    cut = robust_c * robust_scale(res.residual, 1.0)
    bad = res.residual > cut
    with smap.lock:
        smap.update_geometry(poses, pts, res.points)
        for i, kid in enumerate(order):
            m = bad & (pb.obs_cam == i)
            if m.any():
                smap.remove_observations(kid, pts[pb.obs_pt[m]])
        n_obs = smap.points.n_obs[pts]
        smap.remove_points(pts[(n_obs < 2) & smap.points.alive[pts]])
    return {
        "cost_initial": res.cost_initial,
        "cost_final": res.cost_final,
        "median_error": float(np.median(res.residual)),
        "outliers": float(bad.sum()),
        "aborted": float(res.aborted),
    }
