"""Hull contact response and collision-event counting.

Each physics step the scene reports the hull's contacts (:class:`~monoexplore.sim.interfaces.
Contact`: unit normal from the surface towards the drone, penetration depth, surface name).
A contact pushes the hull out along its normal and removes the inward part of the velocity
(perfectly inelastic, frictionless). A *collision event* is a rising edge of contact with one
surface: a surface must have been free for ``release_s`` before touching it again counts anew.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from monoexplore.clock import s_to_ns
from monoexplore.sim.interfaces import Contact
from monoexplore.sim.vehicle import VehicleState

#: A contact whose normal points up more than this is "something below" (floor, desk top).
SUPPORT_NORMAL_Z = 0.7


@dataclass(frozen=True, slots=True)
class Touch:
    """One resolved contact: what was hit and how fast the hull moved into it."""

    surface: str
    normal_z: float
    impact_speed_mps: float

    @property
    def is_support(self) -> bool:
        return self.normal_z > SUPPORT_NORMAL_Z


@dataclass(frozen=True, slots=True)
class CollisionEvent:
    stamp_ns: int
    surface: str
    impact_speed_mps: float
    crash: bool


def resolve_contact(s: VehicleState, contact: Contact) -> Touch:
    """Push the hull out of ``contact`` along its normal n; remove the inward velocity
    ``v_n = v . n < 0``. Returns the touch with impact speed ``max(0, -v_n)``."""
    nx, ny, nz = (float(v) for v in contact.normal)
    pen = max(0.0, float(contact.penetration_m))
    s.x += nx * pen
    s.y += ny * pen
    s.z += nz * pen
    vn = s.vx * nx + s.vy * ny + s.vz * nz
    if vn < 0.0:
        s.vx -= vn * nx
        s.vy -= vn * ny
        s.vz -= vn * nz
    return Touch(contact.surface, nz, max(0.0, -vn))


class ContactTracker:
    """Rising-edge detector per surface name, with a release time against flicker."""

    def __init__(self, release_s: float) -> None:
        self._release_ns = s_to_ns(release_s)
        self._last_seen_ns: dict[str, int] = {}

    def new_touches(self, touches: Sequence[Touch], stamp_ns: int) -> list[Touch]:
        """Touches of surfaces not in contact during the last ``release_s`` (strongest per
        surface). Every touch refreshes its surface's last-seen time."""
        fresh: dict[str, Touch] = {}
        for t in touches:
            last = self._last_seen_ns.get(t.surface)
            if last is None or stamp_ns - last > self._release_ns:
                prev = fresh.get(t.surface)
                if prev is None or t.impact_speed_mps > prev.impact_speed_mps:
                    fresh[t.surface] = t
        for t in touches:
            self._last_seen_ns[t.surface] = stamp_ns
        return list(fresh.values())
