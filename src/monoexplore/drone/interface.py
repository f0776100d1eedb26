"""The drone as the autonomy stack sees it: commands in, sensor messages out.

This is exactly what a real AR.Drone 2.0 gives (front camera images, navdata, ultrasound
altitude, battery) and accepts (take off, land, emergency, ``CmdVel``). A simulated drone
implements it too; its ground truth is reachable only through the simulator's separate
evaluation interface, never through this one.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from monoexplore.clock import Clock
from monoexplore.geometry.camera import CameraModel
from monoexplore.messages import Altimeter, CmdVel, Image, Navdata

SensorMessage = Image | Navdata | Altimeter


@runtime_checkable
class Drone(Protocol):
    @property
    def clock(self) -> Clock:
        """The clock that stamps every message (simulated or wall time)."""
        ...

    @property
    def camera(self) -> CameraModel:
        """The front camera's calibration (as loaded from its camera_info YAML)."""
        ...

    def takeoff(self) -> None:
        """Start motors and climb to the drone's take-off height (~1 m), then hover."""
        ...

    def land(self) -> None:
        """Descend and stop motors on touchdown."""
        ...

    def emergency(self) -> None:
        """Cut the motors at once."""
        ...

    def send(self, cmd: CmdVel) -> None:
        """Set the current velocity command (held until the next one; all zeros = hover)."""
        ...

    def spin(self, duration_ns: int) -> list[SensorMessage]:
        """Let ``duration_ns`` pass (simulated: step; hardware: wait) and return the sensor
        messages that *arrived* in that time, in arrival order. Each message's header stamp is
        its capture time, which is earlier than its arrival by the sensor's latency."""
        ...
