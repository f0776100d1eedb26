"""``monoexplore replay run.mcap``: feed the recorded SLAM map, poses, SLAM status, altimeter,
rescale events and the communication node's requests back through a fresh exploration manager
and check that it makes the same decisions (openpilot-style process replay)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from monoexplore.bus import Bus, read_recording, scan_recording
from monoexplore.bus.errors import RecordingError
from monoexplore.clock import SimClock
from monoexplore.errors import ConfigError, DatasetError
from monoexplore.explore import Planner
from monoexplore.explore.config import ExploreConfig, StrategyKind
from monoexplore.fusion.types import FusionEvent
from monoexplore.messages import DroneState, Event, Strategy
from monoexplore.mission.config import MissionConfig, mission_config_from
from monoexplore.mission.nodes import (
    NOTHING_TO_EXPLORE,
    TASK_FAILED,
    ExplorationNode,
    decision_record,
)
from monoexplore.mission.topics import mission_registry

INPUTS = ("/slam/points", "/ekf/pose", "/slam/status", "/drone/altimeter", "/planner/strategy",
          "/events", "/slam/view_origin", "/slam/view_points", "/perception/blank_view",
          "/perception/floor_points")


def recorded_decisions(path: str | Path) -> list[dict]:
    """The run's decisions in order: SENDING_ACTION answers and "nothing to explore" events."""
    out: list[dict] = []
    for rm in read_recording(path, ["/planner/strategy", "/events"]):
        m = rm.msg
        if isinstance(m, Strategy) and m.drone_state is DroneState.SENDING_ACTION:
            out.append(decision_record(m, "action"))
        elif isinstance(m, Event) and m.name == NOTHING_TO_EXPLORE:
            out.append({"kind": "none"})
    return out


def _is_input(topic: str, msg: object) -> bool:
    if isinstance(msg, Strategy):
        return msg.drone_state is not DroneState.SENDING_ACTION  # requests, not answers
    if isinstance(msg, Event) and topic == "/events":
        return msg.name in (FusionEvent.RESCALE, FusionEvent.MAP_RESET, TASK_FAILED)
    return True


def replay_run(mcap_path: str | Path, explore: ExploreConfig | None = None) -> dict:
    """Replay and compare; ``explore`` defaults to the mission default with the recorded
    strategy (from the recording's metadata)."""
    path = Path(mcap_path)
    if not path.is_file():
        raise DatasetError(f"recording {path} does not exist")
    info = scan_recording(path)
    if info.message_count == 0:  # not an MCAP, or one cut before its first message
        raise RecordingError(f"{path} holds no recorded messages: not a monoexplore recording")
    meta = info.metadata.get("monoexplore", {})
    # the run's own configuration (issue 12: recorded with it); older recordings: defaults
    mission = MissionConfig()
    if "config_yaml" in meta:
        try:
            mission = mission_config_from(yaml.safe_load(meta["config_yaml"]))
        except (yaml.YAMLError, ConfigError) as exc:
            raise RecordingError(f"{path}: its recorded configuration does not load: "
                                 f"{exc}") from None
    cfg = explore or mission.explore
    if explore is None and "strategy" in meta and "config_yaml" not in meta:
        cfg = dataclasses.replace(cfg, strategy=StrategyKind(meta["strategy"]))
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    node = ExplorationNode(bus, Planner(cfg), mission.mission.view_period_ms * 1_000_000,
                           mission.blank_view)
    replayed: list[dict] = []
    bus.subscribe("/planner/strategy", lambda s: replayed.append(decision_record(s, "action"))
                  if s.drone_state is DroneState.SENDING_ACTION else None)
    bus.subscribe("/events", lambda e: replayed.append({"kind": "none"})
                  if e.name == NOTHING_TO_EXPLORE else None)
    n = 0
    for rm in read_recording(path, INPUTS):
        if not _is_input(rm.topic, rm.msg):
            continue
        if rm.log_time_ns > clock.now_ns():
            clock.set_ns(rm.log_time_ns)
        bus.publish(rm.topic, rm.msg)
        n += 1
    original = recorded_decisions(path)
    mismatches = [{"index": i, "recorded": a, "replayed": b}
                  for i, (a, b) in enumerate(zip(original, replayed, strict=False))
                  if _strip(a) != _strip(b)]
    same = not mismatches and len(original) == len(replayed)
    return {"recording": str(path), "complete_recording": info.complete,
            "strategy": cfg.strategy.value, "messages_replayed": n,
            "decisions_recorded": len(original), "decisions_replayed": len(replayed),
            "mismatches": mismatches[:10], "same_decisions": same,
            "planner_ms_p50": _p50(node.planner.decision_ms)}


def _strip(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "kind"} | {"none": d.get("kind") == "none"}


def _p50(v: list[float]) -> float | None:
    return sorted(v)[len(v) // 2] if v else None
