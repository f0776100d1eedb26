"""The render worker process (see :mod:`monoexplore.sim.render_process`).

Run as ``python -m monoexplore.sim.render_server``: reads ``(RenderSpec, shm_name, slots)``,
builds the renderer and answers ``("ready",)``; then for each ``("render", ticket, T)`` renders
into ring slot ``ticket % slots`` and answers ``("done", ticket)``. Any failure answers
``("error", message)`` and exits. End of input ends it. Not imported by the package.
"""

from __future__ import annotations

import os
import pickle
import sys
from multiprocessing import resource_tracker, shared_memory

import numpy as np


def _reply(out, msg: tuple) -> None:
    pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
    out.flush()


def serve() -> None:
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # stray prints must not corrupt the protocol
    try:
        spec, shm_name, slots = pickle.load(inp)
        os.environ.setdefault("MUJOCO_GL", "egl")
        from monoexplore.sim.render import MujocoRenderer
        from monoexplore.sim.scene import RoomScene

        shm = shared_memory.SharedMemory(name=shm_name)
        # the parent owns (and unlinks) the segment; this process must not track it
        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
        cam = spec.camera
        ring = np.ndarray((slots, cam.height, cam.width, 3), np.uint8, buffer=shm.buf)
        scene = RoomScene(spec.room, texels_per_m=spec.texels_per_m)
        renderer = MujocoRenderer(scene, cam, noise_std=spec.noise_std,
                                  auto_exposure=spec.auto_exposure, seed=spec.seed)
    except Exception as exc:  # reported to the parent, which raises it
        _reply(out, ("error", f"{type(exc).__name__}: {exc}"))
        return
    _reply(out, ("ready",))
    try:
        while True:
            try:
                _, ticket, T = pickle.load(inp)
            except EOFError:
                break
            ring[ticket % slots] = renderer.render(T)
            _reply(out, ("done", ticket))
    except Exception as exc:
        _reply(out, ("error", f"{type(exc).__name__}: {exc}"))
    finally:
        renderer.close()
        del ring
        shm.close()


if __name__ == "__main__":
    serve()
