"""The one drone interface the autonomy stack uses; the simulator and (later) hardware
backends implement it. Nothing here knows about ground truth."""

from monoexplore.drone.interface import Drone, SensorMessage

__all__ = ["Drone", "SensorMessage"]
