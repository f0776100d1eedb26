"""Residuals between the fused pose's motion and the navdata odometry, from a recording.

    python scripts/tuning/pose_odometry.py RUN_DIR/run.mcap [--window 3.0] [--truth]

For each window of ``--window`` seconds (sampled every 0.5 s) it prints the distribution of
|delta fused xy - R(yaw offset) delta odometry xy| where the odometry integrates the navdata
velocities (heading frame) with the navdata yaw, and the yaw offset is fused yaw - navdata
yaw at the window's end: the quantity ``mission.PoseOdometryCheck`` watches. A reading aid
for choosing its thresholds on training flights. With ``--truth`` it also reads the run
folder's trajectory.csv (evaluation side) and prints, per window, how far the estimated
displacement was from the true one and the estimate's error at the window's end.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from monoexplore.bus.reader import read_recording
from monoexplore.geometry.transforms import quat_to_matrix


def series(mcap: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pose, nav, states = [], [], []
    odo, last = np.zeros(2), None
    for m in read_recording(mcap, ["/ekf/pose", "/drone/navdata", "/mission/state"]):
        t = m.log_time_ns * 1e-9
        if m.topic == "/drone/navdata":
            n = m.msg
            if last is not None:
                dt = t - last
                c, s = math.cos(n.yaw_rad), math.sin(n.yaw_rad)
                if math.isfinite(n.vx_mps) and math.isfinite(n.vy_mps):
                    odo = odo + dt * np.array((c * n.vx_mps - s * n.vy_mps,
                                               s * n.vx_mps + c * n.vy_mps))
            last = t
            nav.append((t, odo[0], odo[1], n.yaw_rad))
        elif m.topic == "/ekf/pose":
            R = quat_to_matrix(m.msg.orientation)
            pose.append((t, m.msg.position[0], m.msg.position[1],
                         math.atan2(R[1, 0], R[0, 0])))
        else:
            states.append((t, m.msg.detail["to"]))
    return np.array(pose), np.array(nav), states


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mcap")
    ap.add_argument("--window", type=float, default=3.0)
    ap.add_argument("--show", type=float, default=0.5, help="print windows above this (m)")
    ap.add_argument("--truth", action="store_true", help="also trajectory.csv beside it")
    args = ap.parse_args()
    pose, nav, states = series(args.mcap)
    truth = None
    if args.truth:
        from pathlib import Path

        rows = [ln.split(",") for ln in
                (Path(args.mcap).parent / "trajectory.csv").read_text().splitlines()
                if ln and not ln.startswith(("#", "t_s"))]
        truth = np.array([[float(v) for v in r[:7]] for r in rows if r[4]])
        t_first = pose[0, 0]  # the recording's clock vs flight time: align on the first pose
        truth[:, 0] += t_first - truth[0, 0]
    w = args.window
    out = []
    for t1 in np.arange(pose[0, 0] + w, pose[-1, 0], 0.5):
        i0, i1 = np.searchsorted(pose[:, 0], [t1 - w, t1])
        j0, j1 = np.searchsorted(nav[:, 0], [t1 - w, t1])
        i1, j1 = min(i1, len(pose) - 1), min(j1, len(nav) - 1)
        df = pose[i1, 1:3] - pose[i0, 1:3]
        do = nav[j1, 1:3] - nav[j0, 1:3]
        off = math.atan2(math.sin(pose[i1, 3] - nav[j1, 3]), math.cos(pose[i1, 3] - nav[j1, 3]))
        c, s = math.cos(off), math.sin(off)
        do_map = np.array((c * do[0] - s * do[1], s * do[0] + c * do[1]))
        st = [s_ for ts, s_ in states if ts <= t1]
        extra = ""
        if truth is not None:
            k0, k1 = np.searchsorted(truth[:, 0], [t1 - w, t1])
            k1 = min(k1, len(truth) - 1)
            dtrue = truth[k1, 1:3] - truth[k0, 1:3]
            dest = truth[k1, 4:6] - truth[k0, 4:6]
            extra = (f"  est-vs-true step {np.linalg.norm(dest - dtrue):5.2f}  err "
                     f"{np.linalg.norm(truth[k1, 4:6] - truth[k1, 1:3]):5.2f}")
        out.append((t1, float(np.linalg.norm(df - do_map)), float(np.linalg.norm(do)),
                    float(np.linalg.norm(df)), (st[-1] if st else "-") + extra))
    r = np.array([o[1] for o in out])
    print(f"{len(r)} windows of {w} s: residual p50 {np.median(r):.3f} m, p90 "
          f"{np.percentile(r, 90):.3f}, p99 {np.percentile(r, 99):.3f}, max {r.max():.3f}")
    for t1, res, lo, lf, st in out:
        if res > args.show:
            print(f"  t={t1:7.1f}  residual {res:5.2f} m  |odo| {lo:5.2f}  |fused| {lf:5.2f}  {st}")


if __name__ == "__main__":
    main()


def replay_check(mcap: str, cfg, jumps: frozenset[str] = frozenset({"pose_relocated"})
                 ) -> list[tuple[float, float | None, float | None]]:
    """Run :class:`PoseOdometryCheck` with ``cfg`` over a recording as the mission does
    (windows only in HOVERING and MOVING, restarted on the events named in ``jumps``); the
    trips:
    (time from the first pose, residual, yaw deviation). The recording's own mission did
    whatever it did after a trip: a trip here is where the check *would* have fired."""
    from monoexplore.mission.consistency import PoseOdometryCheck

    check, trips, state, t0 = PoseOdometryCheck(cfg), [], None, None
    for m in read_recording(mcap, ["/ekf/pose", "/drone/navdata", "/mission/state", "/events"]):
        t = m.log_time_ns
        if m.topic == "/drone/navdata":
            check.on_nav(t, m.msg.vx_mps, m.msg.vy_mps, m.msg.yaw_rad)
        elif m.topic == "/mission/state":
            state = m.msg.detail["to"]
        elif m.topic == "/events":
            if m.msg.name in jumps:
                check.reset()
        else:
            t0 = t if t0 is None else t0
            if state not in ("hovering", "moving"):
                check.reset()
                continue
            R = quat_to_matrix(m.msg.orientation)
            check.on_pose(t, m.msg.position[0], m.msg.position[1],
                          math.atan2(R[1, 0], R[0, 0]))
            if check.update(t):
                trips.append(((t - t0) * 1e-9, check.last_residual, check.last_yaw_dev_deg))
                check.reset()
    return trips
