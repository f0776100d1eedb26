"""Exploration manager cores (thesis §3.3, §5.2-5.3): map points + fused pose -> Strategy.

Pure algorithms: no bus, no threads, no simulator. Start with :class:`Planner`.
"""

from monoexplore.explore.config import DistanceMethod, ExploreConfig, StrategyKind
from monoexplore.explore.decision import Decision, DecisionKind
from monoexplore.explore.grid import DronePose, GridGeometry
from monoexplore.explore.planner import Planner

__all__ = [
    "Decision",
    "DecisionKind",
    "DistanceMethod",
    "DronePose",
    "ExploreConfig",
    "GridGeometry",
    "Planner",
    "StrategyKind",
]
