"""The station's own logged topic: what the page shows that is not on a logged bus topic.

Keyframes, the metric scale and its accuracy, the EKF speed and the loop's tick figures are
read in the mission thread (not published by any node), and ``/slam/map`` is not recorded. The
live session writes them, twice a second, as an ``Event`` on ``/station/probe`` straight into
its recording, so that a replay can fill the same panels. The mission's bus is not changed:
the recorder is given a :class:`RecordingView` of it whose registry has the extra topic.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from monoexplore.bus import Bus, Subscription, TopicRegistry, TopicSpec
from monoexplore.messages import Event

PROBE, PROBE_EVENT = "/station/probe", "station_probe"
STATION_PROBE = TopicSpec(
    PROBE, Event, None, True, None, publisher="station", subscribers=("station",),
    description="the ground station's panel figures not on any logged topic (keyframes, "
                "scale, scale accuracy/std, EKF speed, flight time, loop tick), 2 Hz")


def has_topic(registry: TopicRegistry, name: str) -> bool:
    """``name in registry`` (the registry's lookup raises TopicError, not KeyError)."""
    return name in set(registry)


def with_station_topics(registry: TopicRegistry) -> TopicRegistry:
    """``registry`` plus the station's topic (if it is not there yet)."""
    return registry if has_topic(registry, PROBE) else registry.extended(STATION_PROBE)


class RecordingView:
    """The bus as an :class:`~monoexplore.bus.McapRecorder` sees it: the same clock and
    subscriptions, a registry with the station's topic too. The station's messages are not
    published on the bus (no node listens); they go to ``McapRecorder.record`` directly."""

    def __init__(self, bus: Bus) -> None:
        self.bus, self.clock = bus, bus.clock
        self.registry = with_station_topics(bus.registry)

    def subscribe(self, topic: str, callback: Callable[[Any], None]) -> Subscription:
        if has_topic(self.bus.registry, topic):
            return self.bus.subscribe(topic, callback)
        return Subscription(topic, lambda: None)  # written by the station itself
