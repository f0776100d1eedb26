"""The topic registry: every topic's message type, expected rate, liveness limit and whether it
is recorded -- in ONE table (:data:`TOPICS`), as openpilot's ``services`` list.

Rates are nominal publication rates in Hz (``None`` = event-driven: no rate check). A consumer
treats an input as *stale* once nothing has arrived for ``stale_after_s`` and as *off rate* when
it arrives slower than ``min_rate_hz`` (see :mod:`monoexplore.bus.liveness`); stale input means
hover (or land), never act on old data.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

from monoexplore.bus.errors import TopicError
from monoexplore.messages import (
    Altimeter,
    CmdVel,
    Event,
    GridCells,
    Image,
    Navdata,
    OccupancyGrid,
    Path,
    PointCloud,
    PoseStamped,
    Strategy,
)

# ROS 2 topic names: absolute, '/'-separated tokens of [A-Za-z0-9_], a token not starting with
# a digit, no '//' and no trailing '/'.
_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


@dataclass(frozen=True, slots=True)
class TopicSpec:
    """One row of the registry. ``publisher`` / ``subscribers`` document the wiring."""

    name: str
    msg_type: type
    rate_hz: float | None
    logged: bool
    stale_after_s: float | None
    min_rate_hz: float | None = None  # None: LivenessConfig.min_rate_fraction * rate_hz
    publisher: str = ""
    subscribers: tuple[str, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise TopicError(f"topic name {self.name!r} is not an absolute ROS 2 name "
                             f"like '/slam/pose'")
        if not isinstance(self.msg_type, type):
            raise TopicError(f"topic {self.name}: msg_type must be a class, got "
                             f"{self.msg_type!r}")
        for field in ("rate_hz", "stale_after_s", "min_rate_hz"):
            _positive_or_none(self.name, field, getattr(self, field))
        if self.min_rate_hz is not None and self.rate_hz is None:
            raise TopicError(f"topic {self.name}: min_rate_hz needs a rate_hz")
        if self.min_rate_hz is not None and self.min_rate_hz > self.rate_hz:
            raise TopicError(f"topic {self.name}: min_rate_hz {self.min_rate_hz} exceeds "
                             f"rate_hz {self.rate_hz}")

    @property
    def watched(self) -> bool:
        """Whether a liveness watch means anything here (a staleness limit or a rate)."""
        return self.stale_after_s is not None or self.rate_hz is not None


def _positive_or_none(topic: str, field: str, value: float | None) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TopicError(f"topic {topic}: {field} must be a number or None, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise TopicError(f"topic {topic}: {field} must be finite and > 0, got {value!r}")


class TopicRegistry(Mapping[str, TopicSpec]):
    """An immutable name -> :class:`TopicSpec` table; unknown names raise :class:`TopicError`."""

    def __init__(self, specs: Iterable[TopicSpec]) -> None:
        table: dict[str, TopicSpec] = {}
        for spec in specs:
            if not isinstance(spec, TopicSpec):
                raise TopicError(f"registry entries must be TopicSpec, got {spec!r}")
            if spec.name in table:
                raise TopicError(f"topic {spec.name} is registered twice")
            table[spec.name] = spec
        self._table = table

    def __getitem__(self, name: str) -> TopicSpec:
        try:
            return self._table[name]
        except KeyError:
            raise TopicError(f"unknown topic {name!r}; registered: "
                             f"{', '.join(sorted(self._table))}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._table)

    def __len__(self) -> int:
        return len(self._table)

    def __repr__(self) -> str:
        return f"TopicRegistry({list(self._table)})"

    def logged(self) -> tuple[TopicSpec, ...]:
        """The topics the recorder writes, in table order."""
        return tuple(s for s in self._table.values() if s.logged)

    def of_type(self, msg_type: type) -> tuple[str, ...]:
        """Names of the topics that carry ``msg_type`` (e.g. to route sensor messages)."""
        return tuple(s.name for s in self._table.values() if s.msg_type is msg_type)

    def extended(self, *specs: TopicSpec) -> TopicRegistry:
        """A new registry with ``specs`` appended (names must be new)."""
        return TopicRegistry([*self._table.values(), *specs])


# --- the project's topic table ---------------------------------------------------------------
# Sources: sensor rates are the simulator's defaults (docs/sim_drone.md); "navdata > 100 Hz,
# video > 10 Hz, predicted pose at 30 Hz, no pose for ~110 ms -> hover" is tum_ardrone
# (REFERENCES.md); the Strategy exchange is thesis §5.3.2 (its ``arsec/strategy`` topic).

TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/drone/image", Image, 30.0, True, 0.5, min_rate_hz=10.0,
              publisher="drone", subscribers=("slam", "perception", "communication", "station"),
              description="front camera, distorted RGB 640x360 (frame camera)"),
    TopicSpec("/drone/navdata", Navdata, 200.0, True, 0.1, min_rate_hz=100.0,
              publisher="drone", subscribers=("fusion", "control", "communication", "station"),
              description="attitude, body velocities, altitude, battery (frame base_link)"),
    TopicSpec("/drone/altimeter", Altimeter, 25.0, True, 0.2,
              publisher="drone", subscribers=("fusion", "control", "explore", "station"),
              description="ultrasound range to the surface below, NaN = no echo"),
    TopicSpec("/cmd_vel", CmdVel, 30.0, True, 0.25,
              publisher="control", subscribers=("drone", "fusion", "station"),
              description="normalised velocity command; all zeros = hover"),
    TopicSpec("/slam/pose", PoseStamped, 30.0, True, 0.5, min_rate_hz=10.0,
              publisher="slam", subscribers=("fusion", "station"),
              description="camera pose in the SLAM's own frame and scale, while tracking"),
    TopicSpec("/slam/points", PointCloud, None, True, None,
              publisher="fusion", subscribers=("explore", "communication", "station"),
              description="SLAM map points converted to the metric map frame, on map change"),
    TopicSpec("/ekf/pose", PoseStamped, 30.0, True, 0.11,
              publisher="fusion", subscribers=("explore", "station"),
              description="fused drone pose (base_link in map), tum_ardrone's predicted pose"),
    TopicSpec("/ekf/path", Path, 1.0, True, None,
              publisher="fusion", subscribers=("station",),
              description="the estimated flown path (map frame), for display"),
    TopicSpec("/map/occupancy", OccupancyGrid, None, True, None,
              publisher="explore", subscribers=("station",),
              description="occupancy grid from feature density (thesis §5.2)"),
    TopicSpec("/map/visited", GridCells, None, True, None,
              publisher="explore", subscribers=("station",),
              description="visited-map cells (thesis §5.2.3)"),
    TopicSpec("/planner/strategy", Strategy, None, True, None,
              publisher="explore, communication",
              subscribers=("explore", "communication", "station"),
              description="thesis Strategy exchange: DRONE_HOVERING/MOVING/AVOIDING, "
                          "SENDING_ACTION"),
    TopicSpec("/planner/target", PoseStamped, None, True, None,
              publisher="communication", subscribers=("station",),
              description="the current target pose (map frame)"),
    TopicSpec("/events", Event, None, True, None,
              publisher="drone, slam, fusion, control, explore, communication",
              subscribers=("drone", "slam", "explore", "communication", "station"),
              description="named events: tracking lost, rescale, target reached, collision"),
)


def default_registry() -> TopicRegistry:
    """The project's topic table as a registry."""
    return TopicRegistry(TOPICS)
