"""Ground truth of a simulated flight: the SEPARATE evaluation interface.

:class:`TruthProbe` is what evaluation, dataset recording and the simulator's own privileged
controller read. The :class:`~monoexplore.drone.interface.Drone` protocol never exposes any of
it; the autonomy stack must not import this module (import-linter enforces it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from monoexplore.clock import Clock, ns_to_s
from monoexplore.geometry.transforms import camera_pose_world, make_T, rpy_to_matrix
from monoexplore.messages import FlightState
from monoexplore.sim.collision import CollisionEvent
from monoexplore.sim.dynamics import QuadrotorDynamics
from monoexplore.sim.flight_states import IN_FLIGHT
from monoexplore.sim.vehicle import VehicleState

if TYPE_CHECKING:
    from monoexplore.world.room import Room


@dataclass(frozen=True, slots=True)
class CollisionRecord:
    """A collision event with the true hull pose (world frame) of the physics tick that
    produced it, after the contact was resolved (the hull just touches the surface)."""

    event: CollisionEvent
    position: tuple[float, float, float]
    yaw: float


class TruthRecorder:
    """Accumulates the run statistics, one :meth:`update` per physics tick."""

    def __init__(
        self,
        clearance: Callable[[np.ndarray], float],
        physics_dt_ns: int,
        clearance_period_ns: int = 20_000_000,  # 50 Hz
    ) -> None:
        self._clearance = clearance
        self._dt_ns = physics_dt_ns
        self._clearance_period_ns = clearance_period_ns
        self._next_clearance_ns = 0
        self.path_length_m = 0.0
        self.flight_time_ns = 0
        self.min_clearance_m: float | None = None
        self.events: list[CollisionEvent] = []
        self.records: list[CollisionRecord] = []

    def update(
        self,
        now_ns: int,
        s: VehicleState,
        previous_xyz: tuple[float, float, float],
        state: FlightState,
        events: list[CollisionEvent],
    ) -> None:
        x0, y0, z0 = previous_xyz
        self.path_length_m += math.sqrt((s.x - x0) ** 2 + (s.y - y0) ** 2 + (s.z - z0) ** 2)
        if events:
            self.events.extend(events)
            pose = (float(s.x), float(s.y), float(s.z))
            self.records.extend(CollisionRecord(e, pose, float(s.yaw)) for e in events)
        if state not in IN_FLIGHT:
            return
        self.flight_time_ns += self._dt_ns
        if now_ns >= self._next_clearance_ns:
            self._next_clearance_ns = now_ns + self._clearance_period_ns
            d = float(self._clearance(np.array((s.x, s.y, s.z))))
            if self.min_clearance_m is None or d < self.min_clearance_m:
                self.min_clearance_m = d


class TruthProbe:
    """Read-only view of the true state and the run statistics (copies, never live arrays)."""

    def __init__(
        self,
        dynamics: QuadrotorDynamics,
        recorder: TruthRecorder,
        camera_offset_body_m: tuple[float, float, float],
        clock: Clock,
        camera_pitch_down_rad: float = 0.0,
    ) -> None:
        self._dyn = dynamics
        self._rec = recorder
        self._cam_offset = np.asarray(camera_offset_body_m, dtype=float)
        self._cam_pitch = float(camera_pitch_down_rad)
        self._clock = clock

    # --- pose and motion -----------------------------------------------------------------

    @property
    def time_ns(self) -> int:
        return self._clock.now_ns()

    @property
    def time_s(self) -> float:
        return ns_to_s(self._clock.now_ns())

    @property
    def position(self) -> np.ndarray:
        s = self._dyn.state
        return np.array((s.x, s.y, s.z))

    @property
    def velocity(self) -> np.ndarray:
        s = self._dyn.state
        return np.array((s.vx, s.vy, s.vz))

    @property
    def rpy(self) -> tuple[float, float, float]:
        s = self._dyn.state
        return s.roll, s.pitch, s.yaw

    @property
    def roll(self) -> float:
        return self._dyn.state.roll

    @property
    def pitch(self) -> float:
        return self._dyn.state.pitch

    @property
    def yaw(self) -> float:
        return self._dyn.state.yaw

    @property
    def yaw_rate(self) -> float:
        return self._dyn.state.yaw_rate

    @property
    def T_world_body(self) -> np.ndarray:
        s = self._dyn.state
        return make_T(rpy_to_matrix(s.roll, s.pitch, s.yaw), self.position)

    @property
    def T_world_cam(self) -> np.ndarray:
        s = self._dyn.state
        return camera_pose_world(self.position, s.roll, s.pitch, s.yaw, self._cam_offset,
                                 self._cam_pitch)

    # --- flight and statistics -----------------------------------------------------------

    @property
    def flight_state(self) -> FlightState:
        return self._dyn.flight_state

    @property
    def crashed(self) -> bool:
        return self._dyn.flight_state is FlightState.CRASHED

    @property
    def collisions(self) -> int:
        return len(self._rec.events)

    @property
    def collision_events(self) -> tuple[CollisionEvent, ...]:
        return tuple(self._rec.events)

    @property
    def collision_records(self) -> tuple[CollisionRecord, ...]:
        """:attr:`collision_events` with the true hull pose at each (same order)."""
        return tuple(self._rec.records)

    def attributed_contacts(self, room: Room) -> list[tuple[CollisionRecord, dict[str, object]]]:
        """Each collision record with the room element it touched (:func:`attribute_contact`
        on :class:`ContactSurfaces` at the recorded pose); evaluation only."""
        records = self.collision_records
        if not records:
            return []
        surfaces = ContactSurfaces(room)
        return [(r, attribute_contact(surfaces.touching(r.position, r.yaw), r.event.surface))
                for r in records]

    @property
    def min_clearance_m(self) -> float | None:
        """Smallest sampled (50 Hz, in flight) distance hull centre -> wall/obstacle; None
        before the first flight."""
        return self._rec.min_clearance_m

    @property
    def path_length_m(self) -> float:
        return self._rec.path_length_m

    @property
    def flight_time_s(self) -> float:
        """Time spent between take-off and touchdown (summed over flights)."""
        return ns_to_s(self._rec.flight_time_ns)

    @property
    def battery_pct(self) -> float:
        return self._dyn.battery.pct


# --- which room element a contact touched (evaluation only) ------------------------------------
class ContactSurfaces:
    """The room's MuJoCo collision solids (:mod:`monoexplore.sim.scene`), queried for what the
    hull touches at a given pose: every solid within ``margin_m`` of the hull, by geom name.

    The simulator's contacts only carry the surface *kind* (``wall``, ``obstacle``...); the
    scene names its solids ``col_wall_{edge}``, ``col_obstacle_{index}``, ``col_floor`` and
    ``col_ceiling``, so re-running the collision query at the recorded pose names the element.
    Textures are generated at 1 texel/m: building it costs milliseconds.
    """

    def __init__(self, room: Room, margin_m: float = 0.003) -> None:
        from monoexplore.sim.scene import RoomScene

        self._scene = RoomScene(room, texels_per_m=1.0)
        self._scene.model.geom_margin[self._scene.hull_geom] = float(margin_m)

    def touching(self, position: tuple[float, float, float], yaw: float) -> list[str]:
        """Names of the solids within the margin of the hull at ``position`` (world) and
        ``yaw``, nearest first."""
        from monoexplore.sim.mujoco_gl import mujoco
        from monoexplore.sim.scene import quat_from_yaw

        sc = self._scene
        m, d = sc.model, sc.data
        d.qpos[0:3] = np.asarray(position, dtype=float)
        d.qpos[3:7] = quat_from_yaw(float(yaw))
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        nearest: dict[str, float] = {}
        for k in range(d.ncon):
            g1, g2 = (int(g) for g in d.contact.geom[k])
            other = g2 if g1 == sc.hull_geom else g1
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, other) or f"geom_{other}"
            nearest[name] = min(float(d.contact.dist[k]), nearest.get(name, math.inf))
        return sorted(nearest, key=nearest.__getitem__)


def geom_kind(geom: str) -> str:
    """The simulator's surface kind of a scene solid (``col_wall_3`` -> ``wall``), as in
    :class:`~monoexplore.sim.interfaces.Contact`; ``""`` for anything else."""
    return geom.removeprefix("col_").split("_")[0] if geom.startswith("col_") else ""


_INDEXED = (("col_wall_", "wall", "edge"), ("col_obstacle_", "obstacle", "index"))


def geom_surface(geom: str) -> dict[str, object] | None:
    """The room element a scene solid stands for: ``{"kind": "wall", "edge": i}``,
    ``{"kind": "obstacle", "index": j}``, ``{"kind": "floor"}``, ``{"kind": "ceiling"}``;
    ``None`` if the name is none of those."""
    if geom in ("col_floor", "col_ceiling"):
        return {"kind": geom.removeprefix("col_")}
    for prefix, kind, key in _INDEXED:
        rest = geom.removeprefix(prefix)
        if rest != geom and rest.isdigit():
            return {"kind": kind, key: int(rest)}
    return None


def attribute_contact(touching: list[str], kind: str) -> dict[str, object]:
    """The element a collision event of surface ``kind`` touched, given the solids in contact
    at its pose: the one solid of that kind, else ``{"kind": "unknown", "geom": ...}`` (none
    found: the event's own surface name; several, e.g. in a corner: ``candidates`` lists them
    -- the simulator counts contacts per kind, so which one it was is not known)."""
    same = [g for g in touching if geom_kind(g) == kind]
    if len(same) == 1 and (surface := geom_surface(same[0])) is not None:
        return surface
    out: dict[str, object] = {"kind": "unknown", "geom": kind or "?"}
    if len(same) > 1:
        out["candidates"] = same
    return out
