"""Drone backends by name (``--drone sim``; issue 12, "a real seam").

``open_backend(spec, room, seed)`` returns a :class:`Backend`: the ``Drone`` the mission flies
(a :class:`DroneHandle` that forwards exactly the ``Drone`` protocol and nothing else, so no
node can reach the simulator through it), the evaluation-only ground truth (``None`` on real
hardware) and the backend's declared :class:`DroneCapabilities`. This is the one place that
knows which class implements which backend.
"""

from monoexplore.backends.registry import (
    BACKENDS,
    Backend,
    DroneCapabilities,
    DroneHandle,
    open_backend,
    parse_drone_spec,
)

__all__ = ["BACKENDS", "Backend", "DroneCapabilities", "DroneHandle", "open_backend",
           "parse_drone_spec"]
