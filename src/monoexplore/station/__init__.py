"""The ground station (issue 7, thesis §5.4): a live web GUI to watch and command the drone.

A bus subscriber (:class:`~monoexplore.station.tap.StationTap`), a producer thread building
latest-wins payloads (:mod:`~monoexplore.station.producer`, :mod:`~monoexplore.station.hub`),
and a ``websockets`` server for the static page and one WebSocket per browser
(:mod:`~monoexplore.station.server`). Commands go through ``mission/commands.py``.
"""

from monoexplore.station.app import StationApp, run_station
from monoexplore.station.config import StationConfig

__all__ = ["StationApp", "StationConfig", "run_station"]
