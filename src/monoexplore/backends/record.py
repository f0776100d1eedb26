"""``monoexplore record --drone tello|ardrone[:HOST]`` (issue 15): a EuRoC/ASL dataset of a
hardware drone's own streams -- camera, navdata, altimeter -- with its motors off, carried by
hand (the usual way to record a SLAM dataset with a drone's camera). Nothing is flown: a
scripted trajectory needs the simulator, and ground truth needs a motion-capture system, so the
dataset has none (``info.yaml``: ``ground_truth: none``); the camera-to-body extrinsics are the
backend's declared mount. Ctrl-C ends the recording early and still finishes it (the rows up to
then are a whole dataset); a lost link is an error and leaves the folder marked incomplete."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from monoexplore import __version__
from monoexplore.backends.registry import open_backend
from monoexplore.dataset.euroc import EurocWriter, make_dataset_folder
from monoexplore.errors import ConfigError, MonoexploreError
from monoexplore.geometry.transforms import body_cam_transform
from monoexplore.messages import Altimeter, Image, Navdata

_SPIN_NS = 20_000_000
#: no message at all for this long: the link is gone (a Tello's state comes at ~10 Hz)
SILENT_S = 3.0


def record_drone(spec: str, seconds: float, out_dir: str | Path,
                 **options: Any) -> dict[str, Any]:
    """Record ``seconds`` of a hardware drone's streams into ``out_dir``; the summary."""
    if not (math.isfinite(seconds) and 0 < seconds <= 3600):
        raise ConfigError(f"--seconds must be in (0, 3600], got {seconds}")
    backend = open_backend(spec, None, 0, **options)
    caps, drone = backend.capabilities, backend.drone
    if caps.simulated:
        backend.close()
        raise ConfigError("record --drone sim: the simulator records with --room and "
                          "--trajectory (ground truth included)")
    out = Path(out_dir)
    T_body_cam = body_cam_transform(caps.camera_offset_body_m, caps.camera_pitch_down_rad)
    info = {
        "drone": spec, "backend": caps.name, "seconds": float(seconds),
        "monoexplore_version": __version__,
        "ground_truth": "none: a hardware recording, motors off, carried by hand",
        "clock_unix_at_zero_s": getattr(drone.clock, "unix_at_zero_s", None),
        "camera_mount": {"offset_body_m": list(caps.camera_offset_body_m),
                         "pitch_down_rad": caps.camera_pitch_down_rad,
                         "source": "the backend's declared mount"},
    }
    counts = {"camera": 0, "navdata": 0, "altimeter": 0}
    interrupted = False
    wall0 = time.perf_counter()
    try:
        make_dataset_folder(out)
        with EurocWriter(out, drone.camera, T_body_cam, info,
                         camera_rate_hz=caps.camera_rate_hz) as writer:
            clock = drone.clock
            t0 = last = clock.now_ns()
            try:
                while clock.now_ns() - t0 < int(seconds * 1e9):
                    msgs = drone.spin(_SPIN_NS)
                    now = clock.now_ns()
                    for m in msgs:
                        if isinstance(m, Image):
                            writer.write_image(m, now)
                            counts["camera"] += 1
                        elif isinstance(m, Navdata):
                            writer.write_navdata(m, now)
                            counts["navdata"] += 1
                        elif isinstance(m, Altimeter):
                            writer.write_altimeter(m, now)
                            counts["altimeter"] += 1
                    if msgs:
                        last = now
                    elif (now - last) * 1e-9 > SILENT_S:
                        raise MonoexploreError(
                            f"record: nothing from {spec} for {SILENT_S:g} s: the link is "
                            "lost (the rows so far are kept, the dataset marked incomplete)")
            except KeyboardInterrupt:
                interrupted = True  # the operator's stop: the dataset so far is whole
            elapsed = (clock.now_ns() - t0) * 1e-9
    finally:
        backend.close()
    return {"dataset": str(out), "drone": spec, "seconds": round(elapsed, 2),
            "wall_seconds": round(time.perf_counter() - wall0, 2), "interrupted": interrupted,
            **{f"{k}_messages": v for k, v in counts.items()}}
