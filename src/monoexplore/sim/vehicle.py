"""The true rigid-body state of the simulated drone (world frame), one named slot per quantity."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(slots=True)
class VehicleState:
    """Mutable, stepped in place by the dynamics (scalar floats: the hot loop avoids NumPy).

    Position (m) and velocity (m/s) in the world frame; ZYX attitude (rad); Euler rates (rad/s);
    last acceleration (m/s^2, world); ``dist_*`` the horizontal disturbance acceleration.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    yaw_rate: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    az: float = 0.0
    dist_x: float = 0.0
    dist_y: float = 0.0

    def body_velocity(self) -> tuple[float, float]:
        """Horizontal ground velocity in the yaw-rotated body frame: (forward, left)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return c * self.vx + s * self.vy, -s * self.vx + c * self.vy
