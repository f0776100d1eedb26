"""THE ONLY PLACE A MISSION READS GROUND TRUTH: the simulator's ``TruthProbe`` is sampled while
flying (kept here, never published, never fed back) and, after landing, the run is scored
against the room file (DESIGN §4-§5) and drawn (thesis Fig. 5.16)."""

from __future__ import annotations

import bisect
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from monoexplore.eval import GridEvaluator, Outcome, RunReport, ate_rmse_m, scale_error
from monoexplore.eval.metrics import world_to_map_xyz
from monoexplore.eval.report import Collision, Surface
from monoexplore.eval.trajectory import umeyama
from monoexplore.messages import Header, OccupancyGrid
from monoexplore.viz.map_figure import save_coverage_plot, save_map_figure
from monoexplore.world.room import Room


@dataclass
class TruthLog:
    """Ground-truth samples of one run (evaluation only). ``probe`` None: a hardware flight
    (no truth while flying): only the estimate and the mission state are sampled, and the
    take-off pose is the room file's start (where the pilot put the drone), if any."""

    probe: object | None  # sim.truth.TruthProbe
    takeoff_xy: tuple[float, float] = (0.0, 0.0)
    takeoff_yaw: float = 0.0
    t_ns: list[int] = field(default_factory=list)
    xyz: list[np.ndarray] = field(default_factory=list)
    cam: list[np.ndarray] = field(default_factory=list)
    est: list[np.ndarray | None] = field(default_factory=list)
    states: list[str | None] = field(default_factory=list)  # the mission's state, per sample

    def __post_init__(self) -> None:
        if self.probe is None:
            return
        p = self.probe.position
        self.takeoff_xy, self.takeoff_yaw = (float(p[0]), float(p[1])), float(self.probe.yaw)

    def sample(self, now_ns: int, est_xyz_map: np.ndarray | None,
               mission_state: str | None = None) -> None:
        self.t_ns.append(int(now_ns))
        if self.probe is not None:
            self.xyz.append(self.probe.position)
            self.cam.append(self.probe.T_world_cam[:3, 3])
        self.est.append(None if est_xyz_map is None else np.asarray(est_xyz_map, dtype=float))
        self.states.append(mission_state)

    def state_at(self, stamp_ns: int) -> str | None:
        """The mission state while the physics tick ``stamp_ns`` ran: the one sampled at the
        last control tick before it (``None`` before the first sample)."""
        i = bisect.bisect_left(self.t_ns, stamp_ns) - 1
        return self.states[i] if 0 <= i < len(self.states) else None

    def to_map(self, xyz_world: tuple[float, float, float]) -> tuple[float, float, float]:
        x, y, z = (float(v) for v in world_to_map_xyz(np.array([xyz_world]), self.takeoff_xy,
                                                      self.takeoff_yaw)[0])
        return (x, y, z)

    def true_xy_map(self) -> np.ndarray:
        if not self.xyz:
            return np.zeros((0, 2))
        return world_to_map_xyz(np.array(self.xyz), self.takeoff_xy, self.takeoff_yaw)[:, :2]

    def ate(self) -> float | None:
        if not self.xyz:
            return None
        pairs = [(e, p) for e, p in zip(self.est, self.xyz, strict=True) if e is not None]
        if not pairs:
            return None
        est, true = (np.array(v) for v in zip(*pairs, strict=True))
        return ate_rmse_m(est, true, self.takeoff_xy, self.takeoff_yaw)

    def true_scale(self, slam_cams: list[tuple[int, np.ndarray, int]]) -> float | None:
        """Metres per SLAM unit of the final map: Sim(3) of GOOD SLAM camera positions onto the
        true camera positions at the same time (at least 10 frames)."""
        if not slam_cams or not self.cam:
            return None
        final = slam_cams[-1][2]
        cams = [(t, c) for t, c, mid in slam_cams if mid == final]
        if len(cams) < 10:
            return None
        idx = np.clip(np.searchsorted(self.t_ns, [t for t, _ in cams]), 0, len(self.t_ns) - 1)
        src, dst = np.array([c for _, c in cams]), np.array(self.cam)[idx]
        if np.ptp(src, axis=0).max() < 1e-6:
            return None
        return float(umeyama(src, dst).scale)


def collision_events(room: Room, truth: TruthLog, takeoff_ns: int | None
                     ) -> tuple[Collision, ...]:
    """Every counted contact of the run: flight time since take-off, true position (map frame),
    the room element touched (the probe's ``attributed_contacts``: the simulator's solid at
    the recorded pose) and the mission state at that moment."""
    attributed = getattr(truth.probe, "attributed_contacts", None)
    pairs = attributed(room) if callable(attributed) else []  # the backend knows its world
    t0 = takeoff_ns if takeoff_ns is not None else 0
    return tuple(
        Collision(
            t_s=max(0.0, (r.event.stamp_ns - t0) * 1e-9),
            position=truth.to_map(r.position),
            surface=Surface.parse("surface", touched),
            mission_state=truth.state_at(r.event.stamp_ns),
            impact_speed_mps=float(r.event.impact_speed_mps), crash=bool(r.event.crash))
        for r, touched in pairs)  # fmt: skip


def visited_grid(occ: OccupancyGrid, visited_mask: np.ndarray) -> OccupancyGrid:
    data = np.where(visited_mask, 100, 0).astype(np.int8).reshape(-1)
    return OccupancyGrid(occ.header, occ.resolution_m, occ.width, occ.height, occ.origin_xy, data)


@dataclass
class RunRecord:
    """What the autonomy stack produced (no truth) plus the wall time: the inputs to scoring."""

    room_name: str
    seed: int
    strategy: str
    outcome: Outcome
    flight_time_s: float
    wall_time_s: float
    grids: list[tuple[float, OccupancyGrid]]
    final_grid: OccupancyGrid
    visited_mask: np.ndarray
    targets_xy: np.ndarray
    est_scale: float | None
    slam_cams: list[tuple[int, np.ndarray, int]]
    tracking_losses: int
    recoveries: int
    slam_track_ms: list[float]
    planner_ms: list[float]
    keyframes: int
    map_points: int
    ablation: str | None = None
    takeoff_ns: int | None = None
    stop_reason: str | None = None  # the mission's words; None: it gives none (-> the outcome)
    unscaled_flight_s: float | None = None
    peak_rss_mb: float | None = None
    stage_cpu_ms_per_s: dict[str, float] | None = None
    faults: tuple[dict[str, object], ...] = ()  # the injected faults (faults.inject)
    workers: tuple[dict[str, object], ...] = ()  # worker processes: deaths, restarts


def _curve(ev: GridEvaluator, rec: RunRecord) -> list[tuple[float, float]]:
    pts = [(min(t, rec.flight_time_s), ev(g).coverage) for t, g in rec.grids]
    pts.append((rec.flight_time_s, ev(rec.final_grid).coverage))
    return [(0.0, 0.0), *pts] if not pts or pts[0][0] > 0 else pts


def _median(v: list[float]) -> float | None:
    return float(np.median(v)) if v else None


def evaluate_run(room: Room | None, truth: TruthLog, rec: RunRecord, out_dir: Path) -> RunReport:
    """Score the run; write map.png, coverage.png and trajectory.csv; return the report.

    With the simulator's truth (``truth.probe``) every figure is scored (``scoring``
    ``simulator``). A hardware flight has none: with a room file its map is scored against
    the floor plan, the drone having taken off at the room's start (``floor_plan``; the
    figures that need the true trajectory are null until ``monoexplore score --truth``), and
    without one nothing is (``none``)."""
    probe = truth.probe
    ev = GridEvaluator(room, truth.takeoff_xy, truth.takeoff_yaw) if room is not None else None
    m = ev(rec.final_grid) if ev is not None else None
    outcome = Outcome.CRASHED if probe is not None and probe.crashed else rec.outcome
    s_true = truth.true_scale(rec.slam_cams)
    est_path = [e[:2] for e in truth.est if e is not None]
    events = collision_events(room, truth, rec.takeoff_ns) if probe is not None else None
    report = RunReport(
        room=rec.room_name, seed=rec.seed, strategy=rec.strategy, outcome=outcome,
        flight_time_s=rec.flight_time_s, wall_time_s=rec.wall_time_s,
        realtime_factor=rec.flight_time_s / rec.wall_time_s if rec.wall_time_s > 0 else None,
        coverage=m.coverage if m is not None else None,
        coverage_curve=tuple(_curve(ev, rec)) if ev is not None else (),
        free_precision=m.free_precision if m is not None else None,
        occupied_precision=m.occupied_precision if m is not None else None,
        occupied_recall=m.occupied_recall if m is not None else None,
        collisions=int(probe.collisions) if probe is not None else None,
        min_clearance_m=float(probe.min_clearance_m or 0.0) if probe is not None else None,
        path_length_m=float(probe.path_length_m) if probe is not None else None,
        tracking_losses=rec.tracking_losses, recoveries=rec.recoveries, ate_rmse_m=truth.ate(),
        scale_error=scale_error(rec.est_scale, s_true) if s_true else None,
        collision_events=events,
        slam_track_ms_p50=_median(rec.slam_track_ms), planner_ms_p50=_median(rec.planner_ms),
        keyframes=rec.keyframes, map_points=rec.map_points, ablation=rec.ablation,
        stop_reason=rec.stop_reason or outcome.value, unscaled_flight_s=rec.unscaled_flight_s,
        peak_rss_mb=rec.peak_rss_mb, stage_cpu_ms_per_s=rec.stage_cpu_ms_per_s,
        faults=rec.faults, workers=rec.workers,
        scoring="simulator" if probe is not None else "floor_plan" if room is not None
        else "none")
    title = f"{rec.room_name} · {rec.strategy} · seed {rec.seed} · {outcome.value}"
    if probe is None:
        title += " · no true path" if room is not None else " · no ground truth"
    save_map_figure(room, rec.final_grid, truth.true_xy_map(), truth.takeoff_xy,
                    truth.takeoff_yaw, out_dir / "map.png", title,
                    visited=visited_grid(rec.final_grid, rec.visited_mask),
                    targets=rec.targets_xy if len(rec.targets_xy) else None,
                    estimated_path_xy_map=np.array(est_path) if est_path else None,
                    metrics=m, ablation=rec.ablation,
                    collisions_xy_map=None if events is None else np.array(
                        [e.position[:2] for e in events]).reshape(-1, 2))
    save_coverage_plot({f"{rec.room_name}/{rec.strategy}/{rec.seed}": report.coverage_curve}
                       if report.coverage_curve else {}, out_dir / "coverage.png",
                       ablation=rec.ablation)
    write_trajectory_csv(truth, rec.takeoff_ns, out_dir / "trajectory.csv", rec.ablation)
    return report


def write_trajectory_csv(truth: TruthLog, takeoff_ns: int | None, path: Path,
                         ablation: str | None = None) -> None:
    """The flown (true) and the estimated position at every control tick, in the map frame,
    with the mission state: ``t_s`` (flight time; before take-off negative), ``true_x, true_y,
    true_z``, ``est_x, est_y, est_z`` (empty without an estimate), ``state``. Evaluation side:
    for ATE and divergence analyses (scripts/tuning/pose_odometry.py --truth). A hardware
    flight has no true columns (empty)."""
    t0 = takeoff_ns if takeoff_ns is not None else (truth.t_ns[0] if truth.t_ns else 0)
    true_map = (world_to_map_xyz(np.array(truth.xyz), truth.takeoff_xy, truth.takeoff_yaw)
                if truth.xyz else np.zeros((0, 3)))
    tmp = path.with_suffix(".csv.part")
    with tmp.open("w", encoding="utf-8") as f:
        if ablation:
            f.write(f"# ABLATION: {ablation}\n")
        f.write("t_s,true_x,true_y,true_z,est_x,est_y,est_z,state\n")
        for k, (t, est, st) in enumerate(zip(truth.t_ns, truth.est, truth.states, strict=True)):
            e = ",,," if est is None else ",".join(f"{v:.4f}" for v in est[:3]) + ","
            xyz = ",,," if not len(true_map) else ",".join(f"{v:.4f}" for v in true_map[k]) + ","
            f.write(f"{(t - t0) * 1e-9:.3f},{xyz}{e}{st or ''}\n")
    tmp.replace(path)


def peak_rss_mb() -> float | None:
    """Peak resident memory, MiB: this process plus its finished (waited-for) children, e.g. a
    closed render worker (``getrusage`` ``ru_maxrss``: KiB on Linux, bytes on macOS). It is
    the process's lifetime peak: run one mission per process for a per-run figure."""
    try:
        import resource
    except ImportError:  # not a Unix
        return None
    peak = sum(resource.getrusage(who).ru_maxrss
               for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return peak / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def empty_grid(header: Header, like: OccupancyGrid) -> OccupancyGrid:
    return OccupancyGrid(header, like.resolution_m, like.width, like.height, like.origin_xy,
                         np.full(like.width * like.height, -1, dtype=np.int8))
