"""The station on the bus: ``Latest`` holders and small bounded accumulators, nothing else.

Every callback here is O(1) (an assignment or a bounded ``deque.append``), so the mission
thread's cost of having a station is the same whether zero, one or a hundred browsers watch,
and whether they read or not: encoding and sending happen in other threads.
"""

from __future__ import annotations

from collections import deque

from monoexplore.bus import Bus, Latest
from monoexplore.messages import DroneState, Event, PoseStamped, Strategy
from monoexplore.mission.commands import (
    GROUND_COMMAND,
    RESULT,
    OperatorCommand,
    OperatorPhase,
    operator_phase,
)
from monoexplore.mission.state_machine import MissionState, MissionTransition
from monoexplore.station.config import StationConfig
from monoexplore.station.topics import PROBE, has_topic

LATEST_TOPICS = ("/drone/navdata", "/drone/altimeter", "/drone/image", "/ekf/pose", "/ekf/path",
                 "/slam/status", "/slam/pose", "/slam/map", "/slam/points", "/map/occupancy",
                 "/map/visited", "/planner/target")
RATE_TOPICS = ("/drone/navdata", "/drone/image", "/drone/altimeter", "/ekf/pose", "/cmd_vel",
               "/slam/status")


class StationTap:
    def __init__(self, bus: Bus, config: StationConfig) -> None:
        self.bus, self.cfg = bus, config
        probe = (PROBE,) if has_topic(bus.registry, PROBE) else ()  # replay: recorded probe
        topics = LATEST_TOPICS + probe
        self.latest: dict[str, Latest] = {t: bus.subscribe_latest(t) for t in topics}
        self.state = MissionState.INITIALISING
        self.took_off = self.started = False
        self.log: deque[dict] = deque(maxlen=40)
        self.log_version = 0
        self.not_explorable: deque[tuple[float, float]] = deque(maxlen=500)
        self.trajectory: deque[tuple[float, float, float]] = deque(
            maxlen=config.max_trajectory_points)
        self._traj_ns = -(10**18)
        self.recent_poses: deque[PoseStamped] = deque(maxlen=64)  # ~2 s: the pose of a frame
        bus.subscribe("/mission/state", self._on_state)
        bus.subscribe(GROUND_COMMAND, self._on_command)
        bus.subscribe("/planner/strategy", self._on_strategy)
        bus.subscribe("/events", self._on_event)
        bus.subscribe("/ekf/pose", self._on_pose)

    @property
    def phase(self) -> OperatorPhase:
        return operator_phase(self.state, self.took_off, self.started)

    def _append(self, entry: dict) -> None:
        self.log.append(entry)
        self.log_version += 1

    def _on_state(self, e: Event) -> None:
        t = MissionTransition.from_event(e)
        self.state = t.new
        self._append({"t_ns": e.header.stamp_ns, "kind": "state", "text":
                      f"{t.old.value} -> {t.new.value} ({t.event.value})"})

    def _on_command(self, e: Event) -> None:
        d = e.detail
        if e.name == RESULT:
            if d["accepted"] and d["command"] == OperatorCommand.TAKEOFF.value:
                self.took_off = True
            if d["accepted"] and d["command"] == OperatorCommand.START.value:
                self.started = True
            text = f"{d['command']}: {'accepted' if d['accepted'] else 'refused'}"
            self._append({"t_ns": e.header.stamp_ns, "kind": "result", "ok": d["accepted"],
                          "text": text + (f" ({d['reason']})" if d["reason"] else "")})
        else:
            who = d["source"] + (" (no token)" if not d["authorised"] else "")
            self._append({"t_ns": e.header.stamp_ns, "kind": "command",
                          "ok": bool(d["authorised"]), "text": f"{d['command']} from {who}"})

    def _on_strategy(self, s: Strategy) -> None:
        if s.drone_state is DroneState.DRONE_AVOIDING:
            self.not_explorable.append((s.x, s.y))

    def _on_event(self, e: Event) -> None:
        if e.name == "task_failed":
            self.not_explorable.append((float(e.detail["x"]), float(e.detail["y"])))

    def _on_pose(self, p: PoseStamped) -> None:
        self.recent_poses.append(p)
        t = p.header.stamp_ns
        if t - self._traj_ns >= self.cfg.trajectory_spacing_s * 1e9:
            self._traj_ns = t
            self.trajectory.append(p.position)
