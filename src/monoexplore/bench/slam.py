"""``monoexplore bench slam``: SLAM accuracy and speed on a recorded flight.

Records (or reuses) a EuRoC dataset of a scripted trajectory, runs the SLAM on the images only
(paced at the camera's real rate by default, so the mapping thread gets the time it would get
on the drone), and compares the camera trajectory with the simulator's ground truth after a
Sim(3) Umeyama alignment. The ground truth is read here, never by the SLAM.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from monoexplore.clock import ns_to_s
from monoexplore.config import to_mapping
from monoexplore.dataset import EurocDataset
from monoexplore.errors import ConfigError, DatasetError
from monoexplore.eval.trajectory import ate_rmse, write_tum
from monoexplore.geometry.transforms import make_T
from monoexplore.messages import Header, Image
from monoexplore.slam import KeyframePolicy, Slam, SlamConfig, TrackingQuality, TrackResult

DEFAULT_SECONDS = 60.0


@dataclass(frozen=True)
class SlamRun:
    """Everything one pass of the SLAM over a dataset produced."""

    stamps_ns: np.ndarray  # (N,) every frame
    results: list[TrackResult]
    track_ms: np.ndarray  # (N,) wall time of each process() call
    track_cpu_ms: np.ndarray  # (N,) CPU time of the calling thread in it (no waiting)
    keyframes: int
    map_points: int
    lost_events: int
    relocalisations: int
    reinitialisations: int


@contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """Small matrices on a shared 2-core machine: multi-threaded BLAS only adds contention."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: the run is slower, not wrong
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def true_camera_poses(ds: EurocDataset, stamps_ns: np.ndarray) -> np.ndarray:
    """T_world_cam (N, 4, 4) at the image stamps: ground-truth body pose (positions
    interpolated, orientations slerped) times the camera extrinsics."""
    gt = ds.groundtruth()
    t = gt.stamps_ns.astype(np.float64)
    q = np.asarray(stamps_ns, np.float64)
    gap = max(t[0] - q.min(), q.max() - t[-1])
    if gap > 0.05e9:
        raise DatasetError(f"{ds.root}: ground truth misses images by {gap / 1e6:.0f} ms")
    q = np.clip(q, t[0], t[-1])  # a first frame a few ms before the first pose
    pos = np.stack([np.interp(q, t, gt.positions[:, k]) for k in range(3)], axis=1)
    rot = Slerp(t, Rotation.from_quat(gt.quats_xyzw))(q).as_matrix()
    T_wb = np.array([make_T(R, p) for R, p in zip(rot, pos, strict=True)])
    return T_wb @ ds.T_body_cam


def run_slam(ds: EurocDataset, config: SlamConfig, inline_mapper: bool = False,
             realtime: bool = True) -> SlamRun:
    """Feed every image to a fresh :class:`Slam`; time each call."""
    results, times, cpu, stamps = [], [], [], []
    with Slam(ds.camera, config, inline_mapper=inline_mapper) as slam:
        wall0 = time.perf_counter()
        t0 = None
        for seq, (stamp, rgb) in enumerate(ds.images()):
            t0 = stamp if t0 is None else t0
            if realtime:
                ahead = ns_to_s(stamp - t0) - (time.perf_counter() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
            tic, cpu0 = time.perf_counter(), time.thread_time()
            results.append(slam.process(Image(Header(seq, int(stamp), "camera"), rgb)))
            times.append(1e3 * (time.perf_counter() - tic))
            cpu.append(1e3 * (time.thread_time() - cpu0))
            stamps.append(int(stamp))
        slam.wait_for_mapper()
        snap = slam.map_snapshot()
        return SlamRun(np.array(stamps, np.int64), results, np.array(times), np.array(cpu),
                       snap.n_keyframes,
                       snap.n_points, slam.lost_events, slam.relocalisations,
                       slam.reinitialisations)


MIN_SEGMENT_FRAMES = 30  # a shorter map segment is not aligned (Sim(3) would overfit it)
WILD_POSITION_M = 0.3  # a GOOD pose this far off (after alignment) counts as wild
WILD_ROTATION_DEG = 10.0


def map_segments(run: SlamRun) -> dict[int, np.ndarray]:
    """Frame indices with a usable pose (not LOST), per SLAM map."""
    seg: dict[int, list[int]] = {}
    for i, r in enumerate(run.results):
        if r.T_world_cam is not None and r.quality is not TrackingQuality.LOST:
            seg.setdefault(r.map_id, []).append(i)
    return {k: np.array(v) for k, v in seg.items()}


def rotation_alignment(T_est: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """The rotation Q minimising sum |Q R_est_i - R_ref_i|_F (chordal mean): aligns the
    orientations on their own, which stays well defined when the positions barely move (a
    spin in place) and the Sim(3) alignment of positions cannot fix the rotation."""
    M = np.einsum("nij,nkj->ik", T_ref[:, :3, :3], T_est[:, :3, :3])
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


@dataclass(frozen=True)
class SegmentErrors:
    position_m: np.ndarray  # (F,) after each map's own Sim(3) alignment
    rotation_deg: np.ndarray  # (F,) after each map's own orientation alignment
    good: np.ndarray  # (F,) the frame was published as GOOD
    scales: list[float]


def segment_errors(run: SlamRun, T_true: np.ndarray,
                   segments: dict[int, np.ndarray]) -> SegmentErrors:
    """Errors after a Sim(3) alignment of each long-enough map segment on its own (each map
    has its own frame and scale)."""
    pos, rot, good, scales = [], [], [], []
    for idx in segments.values():
        if len(idx) < MIN_SEGMENT_FRAMES:
            continue
        T_est = np.array([run.results[i].T_world_cam for i in idx])
        _, al = ate_rmse(T_est[:, :3, 3], T_true[idx, :3, 3])
        pos.append(np.linalg.norm(al.apply(T_est[:, :3, 3]) - T_true[idx, :3, 3], axis=1))
        dR = np.einsum("ij,njk,nlk->nil", rotation_alignment(T_est, T_true[idx]),
                       T_est[:, :3, :3], T_true[idx, :3, :3])
        cos = np.clip((np.trace(dR, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        rot.append(np.rad2deg(np.arccos(cos)))
        good.append(np.array([run.results[i].quality is TrackingQuality.GOOD for i in idx]))
        scales.append(round(al.scale, 4))
    cat = (lambda a: np.concatenate(a) if a else np.zeros(0))  # noqa: E731
    return SegmentErrors(cat(pos), cat(rot), cat(good).astype(bool), scales)


def _ms(x: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(x, q)), 2) if len(x) else None


def evaluate(run: SlamRun, T_true: np.ndarray) -> dict:
    """The benchmark's figures from one run and the true camera poses at its frames.
    Frames before the first initialisation are not counted (there is no map yet)."""
    started = [i for i, r in enumerate(run.results) if r.T_world_cam is not None]
    if not started:
        return {"initialised": False, "ate_sim3_rmse_m": None, "tracked_fraction": 0.0}
    first = started[0]
    after = run.results[first:]
    ok = np.array([r.quality is not TrackingQuality.LOST for r in after])
    segments = map_segments(run)
    se = segment_errors(run, T_true, segments)
    err = se.position_m
    wild = (se.position_m > WILD_POSITION_M) | (se.rotation_deg > WILD_ROTATION_DEG)
    tracking = np.array([r.state.value == "tracking" and not r.events for r in after])
    ms = run.track_ms[first:][tracking]
    steps = np.linalg.norm(np.diff(T_true[first:, :3, 3], axis=0), axis=1)
    return {
        "initialised": True,
        "init_time_s": round(ns_to_s(int(run.stamps_ns[first] - run.stamps_ns[0])), 3),
        "frames": len(run.results),
        "frames_evaluated": len(after),
        "ate_sim3_rmse_m": round(float(np.sqrt(np.mean(err**2))), 4) if len(err) else None,
        "ate_frames": len(err),
        "sim3_scales": se.scales,
        "rotation_rmse_deg": round(float(np.sqrt(np.mean(se.rotation_deg**2))), 3)
        if len(err) else None,
        "wild_good_frames": int((wild & se.good).sum()),
        "wild_threshold": {"position_m": WILD_POSITION_M, "rotation_deg": WILD_ROTATION_DEG},
        "good_position_error_max_m": round(float(err[se.good].max()), 4)
        if se.good.any() else None,
        "tracked_fraction": round(float(ok.mean()), 4),
        "lost_events": run.lost_events,
        "relocalisations": run.relocalisations,
        "reinitialisations": run.reinitialisations,
        "maps": len(segments),
        "track_ms_p50": _ms(ms, 50),
        "track_ms_p95": _ms(ms, 95),
        "track_cpu_ms_p50": _ms(run.track_cpu_ms[first:][tracking], 50),
        "keyframes": run.keyframes,
        "map_points": run.map_points,
        "path_length_m": round(float(steps.sum()), 3),
    }


def _room_name(room: str) -> str:
    """The room's own name for a path or gen:N (the dataset records that name); a spec that
    names no loadable room stays as it is (an existing dataset may still match it)."""
    from monoexplore.errors import RoomError
    from monoexplore.world import load_room

    try:
        return load_room(room).name
    except RoomError:
        return room


def _dataset(room: str | None, trajectory: str | None, dataset_dir: str | None,
             json_path: Path) -> EurocDataset:
    """The dataset to benchmark. An existing dataset decides its own room and trajectory (a
    ``room``/``trajectory`` that is given must match it); otherwise one is recorded (room
    ``airlab`` and trajectory ``survey`` unless given)."""
    if dataset_dir is None or not (Path(dataset_dir) / "mav0").is_dir():
        room, trajectory = room or "airlab", trajectory or "survey"
    name = _room_name(room) if room is not None else None
    folder = Path(dataset_dir) if dataset_dir else json_path.parent / f"dataset_{name}_{trajectory}"
    if not (folder / "mav0").is_dir():
        if folder.exists() and any(folder.iterdir()):  # never record into the user's files
            raise DatasetError(f"{folder} exists and is not a EuRoC dataset (no mav0/): give "
                               "a dataset folder, or a new or empty one to record into")
        from monoexplore.sim.record import record_dataset  # lazy: MuJoCo only when recording

        record_dataset(room, trajectory, DEFAULT_SECONDS, folder)
    ds = EurocDataset(folder)
    for key, want in (("room", name), ("trajectory", trajectory)):
        got = ds.info.get(key)
        if want is not None and got is not None and got != want:
            raise DatasetError(f"{folder}: dataset is {key} '{got}', not '{want}'")
    return ds


def bench_slam(
    room: str | None,
    trajectory: str | None,
    json_path: str,
    keyframe_policy: str | None = None,
    dataset_dir: str | None = None,
    inline_mapper: bool = False,
    realtime: bool = True,
    config: SlamConfig | None = None,
) -> dict:
    """Run the benchmark and write ``json_path`` plus ``<stem>_est.tum`` / ``<stem>_true.tum``
    (estimated poses in the SLAM frame, true camera poses in the world frame) beside it; if
    the SLAM had to start new maps, each further map's poses go to ``<stem>_est_map<id>.tum``
    (its own frame and scale). ``keyframe_policy`` (if given) overrides ``config``'s."""
    base = config or SlamConfig()
    try:
        policy = base.keyframe_policy if keyframe_policy is None else KeyframePolicy(
            keyframe_policy)
    except ValueError as exc:
        raise ConfigError(f"keyframe policy '{keyframe_policy}' is not one of "
                          f"{', '.join(p.value for p in KeyframePolicy)}") from exc
    out = Path(json_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    ds = _dataset(room, trajectory, dataset_dir, out)
    cfg = replace(base, keyframe_policy=policy)
    with _single_threaded_blas():
        run = run_slam(ds, cfg, inline_mapper=inline_mapper, realtime=realtime)
    T_true = true_camera_poses(ds, run.stamps_ns)
    room = ds.info.get("room", room)
    trajectory = ds.info.get("trajectory", trajectory)
    result = {"room": room, "trajectory": trajectory, "keyframe_policy": policy.value,
              "inline_mapper": inline_mapper, "realtime": realtime, "dataset": str(ds.root)}
    result.update(evaluate(run, T_true))
    true_path = out.with_name(out.stem + "_true.tum")
    write_tum(true_path, run.stamps_ns, T_true)
    est_paths = []
    for k, (map_id, idx) in enumerate(sorted(map_segments(run).items(), key=lambda m: -len(m[1]))):
        path = out.with_name(out.stem + ("_est.tum" if k == 0 else f"_est_map{map_id}.tum"))
        write_tum(path, run.stamps_ns[idx], np.array([run.results[i].T_world_cam for i in idx]))
        est_paths.append(str(path))
    result.update(est_tum=est_paths, true_tum=str(true_path), config=to_mapping(cfg))
    out.write_text(json.dumps(result, indent=2))
    return result
