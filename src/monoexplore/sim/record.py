"""Record a scripted flight as a EuRoC/ASL dataset (``monoexplore record``).

The simulator's own *privileged* controller (``TrajectoryFollower``, reading ground truth) flies
a trajectory generated from the room's floor plan through the real inner controller and
dynamics, while every sensor message is written as it arrives. Because this controller reads
ground truth, it lives in the simulator and is never part of the autonomy stack.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monoexplore import __version__
from monoexplore.clock import ns_to_s, s_to_ns
from monoexplore.dataset import EurocWriter
from monoexplore.dataset.euroc import make_dataset_folder
from monoexplore.errors import MonoexploreError
from monoexplore.geometry.transforms import body_cam_transform, rpy_to_quat
from monoexplore.messages import Altimeter, FlightState, Image, Navdata
from monoexplore.sim.drone import SimConfig, SimDrone
from monoexplore.sim.privileged import TrajectoryFollower
from monoexplore.sim.trajectories import Trajectory, make_trajectory
from monoexplore.world import load_room
from monoexplore.world.room import Room


@dataclass(frozen=True)
class RecordConfig:
    control_period_s: float = 0.01  # follower and ground-truth rate: 100 Hz
    takeoff_timeout_s: float = 10.0
    settle_s: float = 3.0


def _write_messages(w: EurocWriter, drone: SimDrone, msgs: list) -> None:
    s = drone.config.sensors
    lat = {
        Image: s_to_ns(s.camera_latency_s),
        Navdata: s_to_ns(s.navdata_latency_s),
        Altimeter: s_to_ns(s.altimeter_latency_s),
    }
    for m in msgs:
        arrival = m.header.stamp_ns + lat[type(m)]
        if isinstance(m, Image):
            w.write_image(m, arrival)
        elif isinstance(m, Navdata):
            w.write_navdata(m, arrival)
        else:
            w.write_altimeter(m, arrival)


def _write_truth(w: EurocWriter, drone: SimDrone) -> None:
    tr = drone.truth
    w.write_groundtruth(tr.time_ns, tr.position, rpy_to_quat(*tr.rpy), tr.velocity)


def _take_off(w: EurocWriter, drone: SimDrone, cfg: RecordConfig) -> None:
    period = s_to_ns(cfg.control_period_s)
    drone.takeoff()
    deadline = drone.clock.now_ns() + s_to_ns(cfg.takeoff_timeout_s)
    while drone.truth.flight_state is not FlightState.HOVERING:
        if drone.clock.now_ns() > deadline:
            raise MonoexploreError("take-off did not finish in time")
        _write_messages(w, drone, drone.spin(period))
        _write_truth(w, drone)


def fly_and_record(
    drone: SimDrone,
    traj: Trajectory,
    writer: EurocWriter,
    cfg: RecordConfig,
    progress: bool = False,
) -> float:
    """Take off, then follow ``traj`` for its whole duration, writing everything. Returns the
    largest distance between the flown and the reference positions."""
    _take_off(writer, drone, cfg)
    follower = TrajectoryFollower(drone.truth, traj, traj.velocity)
    period = s_to_ns(cfg.control_period_s)
    steps = round(traj.duration_s / cfg.control_period_s)
    bar = tqdm(total=steps, disable=not progress, unit="step", desc=f"record {traj.name}")
    worst = 0.0
    try:
        for k in range(steps):
            t = k * cfg.control_period_s
            cmd = follower.command(t)
            drone.send(cmd)
            writer.write_cmd(drone.clock.now_ns(), cmd)
            _write_messages(writer, drone, drone.spin(period))
            _write_truth(writer, drone)
            if t >= cfg.settle_s:  # take-off drift is still being corrected before that
                err = float(np.linalg.norm(drone.truth.position - traj(t + 0.01)[:3]))
                worst = max(worst, err)
            if drone.truth.crashed:
                raise MonoexploreError(f"the scripted flight crashed at t={t:.1f} s")
            if k % 100 == 0:
                bar.set_postfix(sim_s=f"{t:.0f}", frames=writer.frames)
            bar.update(1)
    finally:
        bar.close()
    return worst


class _ScriptedSim:
    """The simulator from the backend registry (like every other user), with its ground truth
    beside the ``Drone``: a scripted recording flies on the truth by design (the follower
    steers on it; the dataset's ground truth is written from it)."""

    def __init__(self, room: Room, seed: int) -> None:
        from monoexplore.backends import open_backend

        self.config = SimConfig()  # the sensors' latencies: arrival times in the dataset
        self._backend = open_backend("sim", room, seed, sim_config=self.config)
        self.truth = self._backend.truth

    def __getattr__(self, name: str):  # the Drone protocol: clock, camera, spin, send, ...
        return getattr(self._backend.drone, name)

    def close(self) -> None:
        self._backend.close()


def record_dataset(
    room_spec: str | Path | Room,
    trajectory: str,
    seconds: float,
    out_dir: str | Path,
    seed: int = 0,
    progress: bool = False,
    config: RecordConfig | None = None,
) -> dict:
    """Record ``trajectory`` in ``room_spec`` for ``seconds`` into ``out_dir``; return a summary."""
    cfg = config or RecordConfig()
    room = room_spec if isinstance(room_spec, Room) else load_room(room_spec)
    traj = make_trajectory(trajectory, room, seconds)
    drone = _ScriptedSim(room, seed)
    out = Path(out_dir)
    sensors = drone.config.sensors
    T_body_cam = body_cam_transform(sensors.camera_offset_body_m, sensors.camera_pitch_down_rad)
    info = {
        "room": room.name,
        "room_spec": str(room_spec) if not isinstance(room_spec, Room) else room.name,
        "trajectory": traj.name,
        "seconds": float(seconds),
        "seed": int(seed),
        "start": {"position": list(room.start.position), "yaw": room.start.yaw},
        "monoexplore_version": __version__,
        "ground_truth": "body pose in the world frame (ENU), for evaluation only",
    }
    wall0 = time.perf_counter()
    try:
        make_dataset_folder(out)
        with EurocWriter(out, drone.camera, T_body_cam, info) as writer:
            worst = fly_and_record(drone, traj, writer, cfg, progress=progress)
            frames = writer.frames
    finally:
        drone.close()
    wall = time.perf_counter() - wall0
    truth = drone.truth
    return {
        "dataset": str(out),
        "room": room.name,
        "trajectory": traj.name,
        "sim_seconds": round(ns_to_s(truth.time_ns), 3),
        "wall_seconds": round(wall, 2),
        "frames": frames,
        "path_length_m": round(truth.path_length_m, 2),
        "collisions": truth.collisions,
        "min_clearance_m": None if truth.min_clearance_m is None else round(
            float(truth.min_clearance_m), 3
        ),
        "max_tracking_error_m": round(worst, 3),
    }



def survey_demo(room_spec: str | Path, out_dir: str | Path, seed: int = 1) -> dict:
    """``monoexplore demo``: a quick look at the simulator. Fly the scripted 60 s survey of a
    room, record it, and draw the flown path over the true floor plan plus camera frames."""
    from monoexplore.dataset import EurocDataset
    from monoexplore.geometry.transforms import quat_to_rpy
    from monoexplore.viz.plots import plot_trajectory, save_mosaic

    out = Path(out_dir)
    room = load_room(room_spec)
    summary = record_dataset(room, "survey", 60.0, out / "dataset", seed=seed, progress=True)
    ds = EurocDataset(out / "dataset")
    gt = ds.groundtruth()
    yaw = np.array([quat_to_rpy(tuple(q))[2] for q in gt.quats_xyzw])
    plot_trajectory(room, gt.positions, yaw, out / "trajectory.png",
                    f"{room.name}: scripted survey (simulator ground truth)")  # fmt: skip
    picks = np.linspace(0, len(ds) - 1, 4).astype(int)
    save_mosaic([ds.load_image(int(i)) for i in picks], out / "camera.png")
    summary.update(trajectory_png=str(out / "trajectory.png"), camera_png=str(out / "camera.png"))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
