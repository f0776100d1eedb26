"""Ground truth of a simulated flight: the SEPARATE evaluation interface.

:class:`TruthProbe` is what evaluation, dataset recording and the simulator's own privileged
controller read. The :class:`~monoexplore.drone.interface.Drone` protocol never exposes any of
it; the autonomy stack must not import this module (import-linter enforces it).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from monoexplore.clock import Clock, ns_to_s
from monoexplore.geometry.transforms import camera_pose_world, make_T, rpy_to_matrix
from monoexplore.messages import FlightState
from monoexplore.sim.collision import CollisionEvent
from monoexplore.sim.dynamics import QuadrotorDynamics
from monoexplore.sim.flight_states import IN_FLIGHT
from monoexplore.sim.vehicle import VehicleState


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
    ) -> None:
        self._dyn = dynamics
        self._rec = recorder
        self._cam_offset = np.asarray(camera_offset_body_m, dtype=float)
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
        return camera_pose_world(self.position, s.roll, s.pitch, s.yaw, self._cam_offset)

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
