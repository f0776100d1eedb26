"""The figures of docs/hardware.md "The SLAM on both drones' cameras": the rendered flight of
tests/test_slam_cameras.py through each camera, its first initialised frame, the share of
GOOD frames after it and the trajectory error after a Sim(3) alignment.

    python scripts/tuning/slam_cameras.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

from monoexplore.eval.trajectory import umeyama
from monoexplore.slam import Slam, SlamConfig, SlamEvent, TrackingQuality
from test_slam_cameras import CAMERAS, DT_NS
from test_slam_scene import box_room, image_msg, sideways_then_arc


def main() -> None:
    for name in sorted(CAMERAS):
        camera = CAMERAS[name]()
        scene = box_room(camera)
        traj = sideways_then_arc(100)[:70]
        slam = Slam(camera, SlamConfig(), inline_mapper=True)
        res = [slam.process(image_msg(scene.render(T), i, (i + 1) * DT_NS), None)
               for i, T in enumerate(traj)]
        slam.close()
        first = next(i for i, r in enumerate(res) if SlamEvent.INITIALISED in r.events)
        good = np.mean([r.quality is TrackingQuality.GOOD for r in res[first:]])
        idx = [i for i, r in enumerate(res)
               if r.T_world_cam is not None and r.quality is not TrackingQuality.LOST]
        est = np.array([res[i].T_world_cam[:3, 3] for i in idx])
        ref = np.array([traj[i][:3, 3] for i in idx])
        err = np.linalg.norm(umeyama(est, ref).apply(est) - ref, axis=1)
        print(f"{name}: initialised at frame {first}, GOOD {good:.3f} after it, "
              f"{len(idx)} frames tracked, Sim(3) RMS {np.sqrt(np.mean(err ** 2)) * 1e3:.1f} mm")


if __name__ == "__main__":
    main()
