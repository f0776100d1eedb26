"""The autonomous mission (issue 6; thesis §4.2, §5.3.1-5.3.2): nodes around the cores on the
bus, the drone state machine (Fig. 4.7), the emergency recovery, the closed-loop runner with its
recording, and the evaluation at the end (the only place ground truth is read).

Launch/wiring layer: it may import the cores, the bus, eval, sim and world; the nodes hand the
cores only sensor messages. Entry points: :func:`monoexplore.mission.runner.explore`,
:func:`monoexplore.mission.replay.replay_run`, :func:`monoexplore.mission.bench.bench_explore`.
"""

from monoexplore.mission.config import FaultConfig, MissionConfig, MissionParams
from monoexplore.mission.state_machine import (
    TRANSITIONS,
    LandingReason,
    MissionEvent,
    MissionState,
    MissionStateMachine,
)

__all__ = [
    "TRANSITIONS",
    "FaultConfig",
    "LandingReason",
    "MissionConfig",
    "MissionEvent",
    "MissionParams",
    "MissionState",
    "MissionStateMachine",
]
