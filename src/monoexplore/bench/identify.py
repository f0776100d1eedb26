"""``monoexplore identify``: fit the EKF motion model (tum_ardrone's c1..c8, the descent factor
and the control delay) to a recorded flight -- navdata and the commands sent, nothing else.

This is how the filter's constants are obtained without reading the simulator's code: record a
flight (``monoexplore record``), then identify. ``bench control`` ships constants found this way
from excitation flights (see docs/fusion.md)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from monoexplore.dataset import EurocDataset
from monoexplore.errors import DatasetError
from monoexplore.fusion.identify import _ACTIVE, FlightLog, identify


def flight_log_from_dataset(ds: EurocDataset) -> FlightLog:
    """Navdata columns and the command log of a EuRoC recording as a :class:`FlightLog`."""
    nav, cmd = ds.navdata(), ds.commands()
    if len(cmd) == 0:
        raise DatasetError(f"{ds.root}: no commands recorded (mav0/cmd0/data.csv is empty)")
    active = np.isin(nav[:, 9].astype(int), [int(s) for s in _ACTIVE])
    return FlightLog(
        t_s=nav[:, 0] * 1e-9, roll=nav[:, 1], pitch=nav[:, 2], yaw=np.unwrap(nav[:, 3]),
        vx=nav[:, 4], vy=nav[:, 5], vz=nav[:, 6], altitude=nav[:, 7], active=active,
        cmd_t_s=cmd[:, 0] * 1e-9, cmd=cmd[:, 1:5],
    )  # fmt: skip


def identify_dataset(dataset_dir: str | Path, json_path: str | None = None) -> dict:
    result = identify(flight_log_from_dataset(EurocDataset(dataset_dir)))
    out = {
        "dataset": str(dataset_dir),
        "params": {k: float(v) for k, v in asdict(result.params).items()},
        "control_delay_ms": float(result.control_delay_ms),
        "rms": {k: float(v) for k, v in result.rms.items()},
        "segments": int(result.segments),
    }
    if json_path:
        Path(json_path).write_text(json.dumps(out, indent=2))
    return out
