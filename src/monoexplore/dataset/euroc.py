"""EuRoC/ASL dataset layout (REFERENCES.md, "Evaluation conventions"), extended for the AR.Drone.

::

    DIR/info.yaml                     what was recorded (room, trajectory, seed, ...)
    DIR/mav0/cam0/data/<ns>.png       distorted RGB frames, file name = capture stamp
    DIR/mav0/cam0/data.csv            #timestamp [ns],filename
    DIR/mav0/cam0/arrival.csv         #timestamp [ns],arrival [ns]  (the camera latency)
    DIR/mav0/cam0/sensor.yaml         EuRoC camera sensor: T_BS, intrinsics, distortion
    DIR/mav0/cam0/camera_info.yaml    the same calibration as ROS camera_info
    DIR/mav0/imu0/data.csv            #timestamp [ns],w_RS_S_x..z [rad s^-1],a_RS_S_x..z [m s^-2]
    DIR/mav0/navdata0/data.csv        AR.Drone navdata: attitude, body velocity, altitude, ...
    DIR/mav0/altimeter0/data.csv      #timestamp [ns],range [m],arrival [ns]
    DIR/mav0/cmd0/data.csv            #timestamp [ns],linear_x,linear_y,linear_z,angular_z
    DIR/mav0/state_groundtruth_estimate0/data.csv
                                      #timestamp [ns],p_RS_R_xyz [m],q_RS_wxyz [],v_RS_R_xyz

Ground truth is the body (``S``) pose in the world (``R``) frame. Everything is plain CSV so the
files load with NumPy, pandas or any EuRoC tool.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from monoexplore.errors import DatasetError
from monoexplore.geometry.camera import CameraModel
from monoexplore.messages import Altimeter, CmdVel, Image, Navdata

CAM_HEADER = ["#timestamp [ns]", "filename"]
ARRIVAL_HEADER = ["#timestamp [ns]", "arrival [ns]"]
IMU_HEADER = [
    "#timestamp [ns]",
    "w_RS_S_x [rad s^-1]",
    "w_RS_S_y [rad s^-1]",
    "w_RS_S_z [rad s^-1]",
    "a_RS_S_x [m s^-2]",
    "a_RS_S_y [m s^-2]",
    "a_RS_S_z [m s^-2]",
]
NAV_HEADER = [
    "#timestamp [ns]",
    "roll [rad]",
    "pitch [rad]",
    "yaw [rad]",
    "vx [m s^-1]",
    "vy [m s^-1]",
    "vz [m s^-1]",
    "altitude [m]",
    "battery [%]",
    "state",
    "arrival [ns]",
]
ALT_HEADER = ["#timestamp [ns]", "range [m]", "arrival [ns]"]
CMD_HEADER = ["#timestamp [ns]", "linear_x", "linear_y", "linear_z", "angular_z"]
GT_HEADER = [
    "#timestamp [ns]",
    "p_RS_R_x [m]",
    "p_RS_R_y [m]",
    "p_RS_R_z [m]",
    "q_RS_w []",
    "q_RS_x []",
    "q_RS_y []",
    "q_RS_z []",
    "v_RS_R_x [m s^-1]",
    "v_RS_R_y [m s^-1]",
    "v_RS_R_z [m s^-1]",
]


def euroc_sensor_yaml(camera: CameraModel, T_body_cam: np.ndarray, rate_hz: float) -> dict:
    """The EuRoC ``sensor.yaml`` of a camera (T_BS = body <- sensor)."""
    return {
        "sensor_type": "camera",
        "comment": "AR.Drone 2.0-like front camera (simulated), distorted images",
        "T_BS": {"cols": 4, "rows": 4, "data": [float(v) for v in np.asarray(T_body_cam).ravel()]},
        "rate_hz": float(rate_hz),
        "resolution": [int(camera.width), int(camera.height)],
        "camera_model": "pinhole",
        "intrinsics": [camera.fx, camera.fy, camera.cx, camera.cy],
        "distortion_model": "radial-tangential",
        "distortion_coefficients": [camera.k1, camera.k2, camera.p1, camera.p2],
    }


class _Csv:
    def __init__(self, path: Path, header: list[str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = path.open("w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(header)

    def row(self, values: list) -> None:
        self._w.writerow(values)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def make_dataset_folder(path: Path) -> None:
    """Create a dataset's folder (and its parents), or say in one line why it cannot be."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatasetError(f"dataset folder {path}: cannot create it "
                           f"({exc.strerror or exc})") from None


class EurocWriter:
    """Streams a flight to disk. PNG encoding runs on a small thread pool (OpenCV releases the
    GIL), so recording keeps up with real time. Use as a context manager: rows already written
    stay on disk if the flight is interrupted."""

    def __init__(
        self,
        root: str | Path,
        camera: CameraModel,
        T_body_cam: np.ndarray,
        info: dict,
        camera_rate_hz: float = 30.0,
        png_compression: int = 1,
    ) -> None:
        self.root = Path(root)
        mav = self.root / "mav0"
        (mav / "cam0" / "data").mkdir(parents=True, exist_ok=True)
        # "complete: false" until the recording finishes: a folder left by an interrupted or
        # killed recording keeps its rows but never passes for a whole dataset
        self._info = {**info, "complete": False}
        (self.root / "info.yaml").write_text(yaml.safe_dump(self._info, sort_keys=False))
        (mav / "cam0" / "sensor.yaml").write_text(
            yaml.safe_dump(euroc_sensor_yaml(camera, T_body_cam, camera_rate_hz), sort_keys=False)
        )
        camera.save_yaml(mav / "cam0" / "camera_info.yaml")
        self._cam = _Csv(mav / "cam0" / "data.csv", CAM_HEADER)
        self._cam_arrival = _Csv(mav / "cam0" / "arrival.csv", ARRIVAL_HEADER)
        self._imu = _Csv(mav / "imu0" / "data.csv", IMU_HEADER)
        self._nav = _Csv(mav / "navdata0" / "data.csv", NAV_HEADER)
        self._alt = _Csv(mav / "altimeter0" / "data.csv", ALT_HEADER)
        self._cmd = _Csv(mav / "cmd0" / "data.csv", CMD_HEADER)
        self._gt = _Csv(mav / "state_groundtruth_estimate0" / "data.csv", GT_HEADER)
        self._csvs = [
            self._cam, self._cam_arrival, self._imu, self._nav, self._alt, self._cmd, self._gt
        ]
        # One encoder thread: the software renderer needs the other core.
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="png")
        self._pending: list[Future] = []
        # Camera noise defeats LZ matching: Huffman-only coding is 20 % faster for the same
        # size as deflate level 1 (measured: 11 ms vs 14 ms, 330 vs 388 KB per frame).
        self._png_params = [
            cv2.IMWRITE_PNG_COMPRESSION,
            int(png_compression),
            cv2.IMWRITE_PNG_STRATEGY,
            cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
        ]
        self.frames = 0

    def __enter__(self) -> EurocWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close()
        if exc_type is None:
            self.finish()

    def finish(self) -> None:
        """Mark the dataset complete (``info.yaml``: ``complete: true``), atomically."""
        tmp = self.root / "info.yaml.tmp"
        tmp.write_text(yaml.safe_dump({**self._info, "complete": True}, sort_keys=False))
        tmp.replace(self.root / "info.yaml")

    def write_image(self, msg: Image, arrival_ns: int) -> None:
        name = f"{msg.header.stamp_ns}.png"
        path = self.root / "mav0" / "cam0" / "data" / name
        bgr = cv2.cvtColor(msg.data, cv2.COLOR_RGB2BGR) if msg.data.ndim == 3 else msg.data
        self._pending.append(self._pool.submit(cv2.imwrite, str(path), bgr, self._png_params))
        if len(self._pending) > 64:
            self._drain(keep=16)
        self._cam.row([msg.header.stamp_ns, name])
        self._cam_arrival.row([msg.header.stamp_ns, arrival_ns])
        self.frames += 1

    def write_navdata(self, msg: Navdata, arrival_ns: int) -> None:
        t = msg.header.stamp_ns
        self._imu.row([t, *msg.gyro_radps, *msg.accel_mps2])
        self._nav.row(
            [
                t,
                msg.roll_rad,
                msg.pitch_rad,
                msg.yaw_rad,
                msg.vx_mps,
                msg.vy_mps,
                msg.vz_mps,
                msg.altitude_m,
                msg.battery_pct,
                int(msg.state),
                arrival_ns,
            ]
        )

    def write_altimeter(self, msg: Altimeter, arrival_ns: int) -> None:
        self._alt.row([msg.header.stamp_ns, msg.range_m, arrival_ns])

    def write_cmd(self, stamp_ns: int, cmd: CmdVel) -> None:
        self._cmd.row([stamp_ns, cmd.linear_x, cmd.linear_y, cmd.linear_z, cmd.angular_z])

    def write_groundtruth(
        self, stamp_ns: int, position: np.ndarray, quat_xyzw: tuple, velocity: np.ndarray
    ) -> None:
        x, y, z, w = quat_xyzw
        self._gt.row([stamp_ns, *map(float, position), w, x, y, z, *map(float, velocity)])

    def _drain(self, keep: int = 0) -> None:
        while len(self._pending) > keep:
            fut = self._pending.pop(0)
            if not fut.result():
                raise DatasetError(f"{self.root}: could not write a PNG frame")

    def flush(self) -> None:
        for c in self._csvs:
            c.flush()

    def close(self) -> None:
        try:
            self._drain()
        finally:
            self._pool.shutdown(wait=True)
            for c in self._csvs:
                c.close()


def _csv_rows(path: Path, ncols: int) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of a CSV with one header row; every row must have ``ncols``."""
    if not path.exists():
        raise DatasetError(f"{path}: missing")
    with path.open() as f:
        reader = csv.reader(f)
        next(reader, None)
        for lineno, row in enumerate(reader, start=2):
            if len(row) != ncols:
                raise DatasetError(f"{path}:{lineno}: expected {ncols} columns, got {len(row)}")
            yield lineno, row


def _load_csv(path: Path, ncols: int) -> np.ndarray:
    """Numeric CSV -> (N, ncols) float64 (exact for ns stamps up to ~104 days)."""
    rows = []
    for lineno, row in _csv_rows(path, ncols):
        try:
            rows.append([float(v) for v in row])
        except ValueError as exc:
            raise DatasetError(f"{path}:{lineno}: not a number ({exc})") from exc
    return np.array(rows, dtype=float).reshape(-1, ncols)


def _load_stamps(path: Path) -> list[tuple[int, str]]:
    """``#timestamp [ns],filename`` rows."""
    out = []
    for lineno, row in _csv_rows(path, 2):
        try:
            out.append((int(row[0]), row[1].strip()))
        except ValueError as exc:
            raise DatasetError(f"{path}:{lineno}: bad timestamp ({exc})") from exc
    return out


@dataclass(frozen=True)
class GroundTruth:
    """Body pose in the world frame: stamps (N,) int64 ns, positions (N,3), quats (N,4) xyzw."""

    stamps_ns: np.ndarray
    positions: np.ndarray
    quats_xyzw: np.ndarray
    velocities: np.ndarray


class EurocDataset:
    """Reads a recorded flight back. Images load lazily, one at a time."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        mav = self.root / "mav0"
        if not mav.is_dir():
            raise DatasetError(f"{self.root}: not a EuRoC/ASL dataset (no mav0/ folder)")
        info_path = self.root / "info.yaml"
        self.info: dict = yaml.safe_load(info_path.read_text()) if info_path.exists() else {}
        if not isinstance(self.info, dict):
            raise DatasetError(f"{info_path}: expected a mapping, got {type(self.info).__name__}")
        if self.info.get("complete") is False:  # (a dataset from before the key is accepted)
            raise DatasetError(f"{self.root}: its recording did not finish (info.yaml "
                               "complete: false; interrupted or killed): record it again")
        self.camera = CameraModel.load_yaml(mav / "cam0" / "camera_info.yaml")
        sensor = yaml.safe_load((mav / "cam0" / "sensor.yaml").read_text())
        try:
            self.T_body_cam = np.array(sensor["T_BS"]["data"], dtype=float).reshape(4, 4)
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{mav / 'cam0' / 'sensor.yaml'}: bad T_BS") from exc
        self.frames = _load_stamps(mav / "cam0" / "data.csv")
        for (a, _), (b, _) in zip(self.frames, self.frames[1:], strict=False):
            if b <= a:
                raise DatasetError(f"{mav / 'cam0' / 'data.csv'}: timestamps not increasing")

    def __len__(self) -> int:
        return len(self.frames)

    def image_path(self, i: int) -> Path:
        return self.root / "mav0" / "cam0" / "data" / self.frames[i][1]

    def load_image(self, i: int) -> np.ndarray:
        path = self.image_path(i)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DatasetError(f"{path}: missing or unreadable frame")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def images(self) -> Iterator[tuple[int, np.ndarray]]:
        for i, (stamp, _) in enumerate(self.frames):
            yield stamp, self.load_image(i)

    def camera_arrivals_ns(self) -> np.ndarray:
        a = _load_csv(self.root / "mav0" / "cam0" / "arrival.csv", 2)
        return a[:, 1].astype(np.int64)

    def navdata(self) -> np.ndarray:
        """(N, 11): stamp, roll, pitch, yaw, vx, vy, vz, altitude, battery, state, arrival."""
        return _load_csv(self.root / "mav0" / "navdata0" / "data.csv", len(NAV_HEADER))

    def imu(self) -> np.ndarray:
        return _load_csv(self.root / "mav0" / "imu0" / "data.csv", len(IMU_HEADER))

    def altimeter(self) -> np.ndarray:
        return _load_csv(self.root / "mav0" / "altimeter0" / "data.csv", len(ALT_HEADER))

    def commands(self) -> np.ndarray:
        return _load_csv(self.root / "mav0" / "cmd0" / "data.csv", len(CMD_HEADER))

    def groundtruth(self) -> GroundTruth:
        """For evaluation only: the autonomy stack never reads this."""
        path = self.root / "mav0" / "state_groundtruth_estimate0" / "data.csv"
        a = _load_csv(path, len(GT_HEADER))
        stamps = a[:, 0].astype(np.int64)  # exact: float64 holds ns integers up to ~104 days
        q_wxyz = a[:, 4:8]
        return GroundTruth(stamps, a[:, 1:4], q_wxyz[:, [1, 2, 3, 0]], a[:, 8:11])


def interpolate_positions(gt: GroundTruth, stamps_ns: np.ndarray) -> np.ndarray:
    """Ground-truth positions linearly interpolated at the given stamps (N, 3)."""
    t = (gt.stamps_ns - gt.stamps_ns[0]).astype(float)
    q = (np.asarray(stamps_ns) - gt.stamps_ns[0]).astype(float)
    return np.stack([np.interp(q, t, gt.positions[:, k]) for k in range(3)], axis=1)

