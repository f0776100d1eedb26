"""``monoexplore score RUN_DIR --room FILE [--truth LOG]``: score a recorded run afterwards
against a floor plan, and against a true trajectory when there is one (evaluation only).

A hardware flight (``explore --drone tello|ardrone``) flies without ground truth: its
``report.json`` holds what the drone knew (outcome, flight time, tracking losses, timings) and
null for the rest. This scores it from what it recorded (``run.mcap``: the occupancy grids, the
fused pose, the take-off command) and from what was measured outside the drone:

* ``--room FILE``: the room's floor plan, the drone having taken off at the file's start pose
  (or at the true trajectory's first pose, with ``--truth``): coverage, its curve, and the
  map's precision and recall (DESIGN §5);
* ``--truth LOG``: a TUM trajectory of the true body pose in the room frame with unix times
  (what ``monoexplore emulate … --truth LOG`` writes, or a motion-capture export): ATE (the
  fused pose at its recorded stamps against the truth interpolated there, the take-off pose
  known; DESIGN §4), the true path length, and the clearance along the path; collisions come
  from ``LOG.json`` (the emulator's simulator counts every hull contact) when it exists, else
  from the path: each entry of the hull centre within the hull radius of a wall or obstacle.

The recording's stamps are on the drone's wall clock; ``explore`` writes that clock's unix time
at zero in the recording's metadata (``clock_unix_at_zero_s``), which meets the truth log.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from monoexplore.bus import read_recording, scan_recording
from monoexplore.bus.recorder import PROFILE_METADATA
from monoexplore.errors import DatasetError
from monoexplore.eval import GridEvaluator, RunReport, ate_rmse_m
from monoexplore.eval.metrics import EvaluationError, path_length_m, world_to_map_xyz
from monoexplore.eval.report import atomic_write, load_report, write_report
from monoexplore.eval.trajectory import read_tum
from monoexplore.messages import Event, GridCells, OccupancyGrid, PoseStamped
from monoexplore.mission.commands import DroneAction, DroneCommand
from monoexplore.mission.evaluation import visited_grid
from monoexplore.mission.events import DRONE_COMMAND
from monoexplore.viz.map_figure import save_coverage_plot, save_map_figure
from monoexplore.world.geometry import distance_to_surfaces
from monoexplore.world.room import Room

#: DESIGN §6: the hull's collision radius (a path-based contact is a centre closer than this)
HULL_RADIUS_M = 0.26
_TOPICS = ["/map/occupancy", "/map/visited", "/ekf/pose", "/events"]


@dataclasses.dataclass(frozen=True)
class TruthTrajectory:
    """A TUM trajectory: unix times (s), positions (N, 3) and yaw (N,) in the room frame."""

    t_s: np.ndarray
    xyz: np.ndarray
    yaw: np.ndarray

    @classmethod
    def load(cls, path: str | Path) -> TruthTrajectory:
        """Read with the project's TUM reader (:func:`~monoexplore.eval.trajectory.read_tum`);
        at least 2 poses, increasing times."""
        p = Path(path)
        if not p.is_file():
            raise EvaluationError(f"--truth {p}: no such file")
        try:
            stamps_ns, poses = read_tum(p)
        except DatasetError as exc:
            raise EvaluationError(f"--truth {exc}") from None
        if len(stamps_ns) < 2:
            raise EvaluationError(f"--truth {p}: fewer than 2 poses")
        if np.any(np.diff(stamps_ns) <= 0):
            raise EvaluationError(f"--truth {p}: timestamps must increase")
        yaw = np.arctan2(poses[:, 1, 0], poses[:, 0, 0])
        return cls(stamps_ns * 1e-9, poses[:, :3, 3].copy(), yaw)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Positions linearly interpolated at ``t_s`` (inside the trajectory's span)."""
        return np.column_stack([np.interp(t_s, self.t_s, self.xyz[:, k]) for k in range(3)])


@dataclasses.dataclass
class _Recorded:
    grids: list[tuple[int, OccupancyGrid]]
    visited: GridCells | None
    pose_ns: np.ndarray
    pose_xyz: np.ndarray
    takeoff_ns: int | None
    unix_at_zero_s: float | None


def _read(run_mcap: Path) -> _Recorded:
    if not run_mcap.is_file():
        raise EvaluationError(f"{run_mcap}: no recording")
    info = scan_recording(run_mcap)
    meta = info.metadata.get(PROFILE_METADATA, {})
    unix0 = meta.get("clock_unix_at_zero_s")
    grids: list[tuple[int, OccupancyGrid]] = []
    visited: GridCells | None = None
    ts: list[int] = []
    xyz: list[tuple[float, float, float]] = []
    takeoff: int | None = None
    for rm in read_recording(run_mcap, _TOPICS):
        m = rm.msg
        if isinstance(m, OccupancyGrid):
            grids.append((m.header.stamp_ns, m))
        elif isinstance(m, GridCells):
            visited = m
        elif isinstance(m, PoseStamped):
            ts.append(m.header.stamp_ns)
            xyz.append(tuple(float(v) for v in m.position))
        elif (isinstance(m, Event) and takeoff is None and m.name == DRONE_COMMAND
              and DroneCommand.from_event(m).action is DroneAction.TAKEOFF):
            takeoff = m.header.stamp_ns
    if not grids:
        raise EvaluationError(f"{run_mcap}: no /map/occupancy message: nothing to score")
    return _Recorded(grids, visited, np.array(ts, dtype=np.int64),
                     np.array(xyz, dtype=float).reshape(-1, 3), takeoff,
                     float(unix0) if unix0 is not None else None)


def _visited_mask(grid: OccupancyGrid, cells: GridCells | None) -> np.ndarray:
    mask = np.zeros(grid.width * grid.height, dtype=bool)
    if cells is None or not len(cells.cells):
        return mask
    c = np.asarray(cells.cells, dtype=float).reshape(-1, 2)
    ix = np.floor((c[:, 0] - grid.origin_xy[0]) / grid.resolution_m).astype(int)
    iy = np.floor((c[:, 1] - grid.origin_xy[1]) / grid.resolution_m).astype(int)
    ok = (ix >= 0) & (ix < grid.width) & (iy >= 0) & (iy < grid.height)
    mask[iy[ok] * grid.width + ix[ok]] = True
    return mask


def _contacts(room: Room, xyz: np.ndarray) -> tuple[int, float]:
    """Path-based contacts (entries within the hull radius) and the smallest clearance."""
    d = distance_to_surfaces(room, xyz)
    inside = d < HULL_RADIUS_M
    entries = int(inside[0]) + int(np.count_nonzero(inside[1:] & ~inside[:-1]))
    return entries, float(d.min())


def score_run(run_dir: str | Path, room: Room, truth_path: str | Path | None = None,
              out_dir: str | Path | None = None) -> RunReport:
    """Score ``run_dir`` (its report.json and run.mcap) against ``room`` (and the true
    trajectory at ``truth_path``); write report.json, map.png and coverage.png in ``out_dir``
    (default ``run_dir/scored``; the run's own files are never written over)."""
    run = Path(run_dir)
    base = load_report(run / "report.json")
    rec = _read(run / "run.mcap")
    out = Path(out_dir) if out_dir is not None else run / "scored"
    if out.resolve() == run.resolve():
        raise EvaluationError("score: --out must not be the run folder (its report is kept)")
    out.mkdir(parents=True, exist_ok=True)
    truth = TruthTrajectory.load(truth_path) if truth_path is not None else None
    t0 = rec.takeoff_ns if rec.takeoff_ns is not None else rec.grids[0][0]
    flight = base.flight_time_s

    takeoff_xy, takeoff_yaw = room.start.position, room.start.yaw
    ate = path_len = None
    collisions: int | None = None
    clearance: float | None = None
    true_xy_map = np.zeros((0, 2))
    if truth is not None:
        if rec.unix_at_zero_s is None:
            raise EvaluationError(f"{run}: the recording has no clock_unix_at_zero_s (not a "
                                  "wall-clock run): it cannot be aligned with a truth log")
        unix_t0 = rec.unix_at_zero_s + t0 * 1e-9
        start = int(np.searchsorted(truth.t_s, unix_t0))
        start = min(max(start, 0), len(truth.t_s) - 1)
        takeoff_xy = (float(truth.xyz[start, 0]), float(truth.xyz[start, 1]))
        takeoff_yaw = float(truth.yaw[start])
        in_flight = (truth.t_s >= unix_t0) & (truth.t_s <= unix_t0 + flight)
        flown = truth.xyz[in_flight]
        if len(flown) >= 2:
            path_len = path_length_m(flown)
            collisions, clearance = _contacts(room, flown)
        true_xy_map = world_to_map_xyz(flown, takeoff_xy, takeoff_yaw)[:, :2] if len(
            flown) else true_xy_map
        summary = Path(truth_path).with_suffix(".json")  # the emulator's own safety figures
        if summary.is_file():
            s = json.loads(summary.read_text(encoding="utf-8"))
            collisions = int(s["collisions"])
            if s.get("min_clearance_m") is not None:
                clearance = float(s["min_clearance_m"])
        pose_unix = rec.unix_at_zero_s + rec.pose_ns * 1e-9
        use = (pose_unix >= truth.t_s[0]) & (pose_unix <= truth.t_s[-1]) & (
            rec.pose_ns >= t0)
        if use.any():
            ate = ate_rmse_m(rec.pose_xyz[use], truth.at(pose_unix[use]), takeoff_xy,
                             takeoff_yaw)

    ev = GridEvaluator(room, takeoff_xy, takeoff_yaw)
    final = rec.grids[-1][1]
    m = ev(final)
    curve = [(min(max((t - t0) * 1e-9, 0.0), flight), ev(g).coverage)
             for t, g in rec.grids if t >= t0]
    curve = _thin(curve, 5.0)
    curve.append((flight, m.coverage))
    if curve[0][0] > 0:
        curve.insert(0, (0.0, 0.0))
    report = dataclasses.replace(
        base, coverage=m.coverage, coverage_curve=tuple(curve),
        free_precision=m.free_precision, occupied_precision=m.occupied_precision,
        occupied_recall=m.occupied_recall, collisions=collisions, min_clearance_m=clearance,
        path_length_m=path_len, ate_rmse_m=ate, collision_events=None,
        scoring="floor_plan+truth_log" if truth is not None else "floor_plan")
    write_report(report, out / "report.json")
    est = rec.pose_xyz[rec.pose_ns >= t0][:, :2]  # the fused pose: already the map frame
    title = (f"{base.room} · {base.strategy} · seed {base.seed} · {base.outcome.value} · "
             f"scored against {room.name}" + (" + truth log" if truth is not None else ""))
    save_map_figure(room, final, true_xy_map, takeoff_xy, takeoff_yaw, out / "map.png", title,
                    visited=visited_grid(final, _visited_mask(final, rec.visited)),
                    estimated_path_xy_map=est if len(est) else None, metrics=m)
    save_coverage_plot({f"{base.room}/{base.strategy}/{base.seed}": report.coverage_curve},
                       out / "coverage.png")
    atomic_write(out / "scored_from.json", json.dumps({
        "run": str(run), "room": room.name, "truth": None if truth_path is None
        else str(truth_path), "takeoff_xy": list(takeoff_xy), "takeoff_yaw": takeoff_yaw},
        indent=2) + "\n")
    return report


def _thin(curve: list[tuple[float, float]], every_s: float) -> list[tuple[float, float]]:
    """Fewer points, never a gap over ``every_s`` that the recording did not have: a point is
    kept when skipping it would leave more than ``every_s`` to the next (DESIGN §4 asks for
    one per 10 s at least)."""
    out: list[tuple[float, float]] = []
    for k, (t, c) in enumerate(curve):
        last = k == len(curve) - 1
        if not out or last or curve[k + 1][0] - out[-1][0] > every_s:
            out.append((t, c))
    return out
