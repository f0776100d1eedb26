"""Flying one task of the exploration manager: a move split into short straight steps at the
current heading, then the turn to the target orientation in small steps in the commanded
direction (thesis §5.3.1: translation direction and rotation ``rot``), so that PTAM keeps
tracking. The last waypoint ends with tum_ardrone's target-reached rule (thesis §5.1.1: only
while tracking is good)."""

from __future__ import annotations

import math

import numpy as np

from monoexplore.control import TargetReachedRule, Waypoint
from monoexplore.control.config import TargetConfig
from monoexplore.control.pid import wrap
from monoexplore.fusion.types import FilterState
from monoexplore.messages import Rotation, Strategy


def translation_steps(start: np.ndarray, goal: np.ndarray, step_m: float) -> list[np.ndarray]:
    """Points every ``step_m`` along the segment start -> goal, the goal last."""
    d = float(np.linalg.norm(goal - start))
    n = max(1, math.ceil(d / step_m - 1e-9))
    return [start + (goal - start) * (k / n) for k in range(1, n + 1)]


def yaw_steps(yaw0: float, yaw1: float, rot: Rotation, step_rad: float) -> list[float]:
    """Headings from ``yaw0`` to ``yaw1`` turning in direction ``rot`` (ANTICLOCKWISE = CCW,
    positive), at most ``step_rad`` apart, ``yaw1`` last (Algorithm 6's direction)."""
    delta = wrap(yaw1 - yaw0)
    if rot is Rotation.ANTICLOCKWISE and delta < 0:
        delta += 2 * math.pi
    elif rot is Rotation.CLOCKWISE and delta > 0:
        delta -= 2 * math.pi
    n = max(1, math.ceil(abs(delta) / step_rad - 1e-9))
    return [wrap(yaw0 + delta * k / n) for k in range(1, n + 1)]


def task_waypoints(state: FilterState, strategy: Strategy, step_m: float,
                   yaw_step_rad: float, path_xy: np.ndarray | None = None,
                   cruise_z: float | None = None) -> list[Waypoint]:
    """The waypoints of one SENDING_ACTION: translate at the current yaw (along ``path_xy``
    if the planner gave a path, else straight) to the cruise height (default: the current
    one), then turn."""
    p0 = state.position.copy()
    goal = np.array([strategy.x, strategy.y, p0[2] if cruise_z is None else cruise_z])
    yaw0 = state.yaw
    corners = [np.array([x, y, goal[2]]) for x, y in (path_xy if path_xy is not None else [])]
    corners = [c for c in corners[1:] if np.linalg.norm(c - goal) > 1e-9] + [goal]
    wps: list[Waypoint] = []
    start = p0
    for c in corners:
        wps += [Waypoint(*p, yaw0) for p in translation_steps(start, c, step_m)]
        start = c
    yaw1 = math.radians(strategy.degree)
    if abs(wrap(yaw1 - yaw0)) > 1e-6:
        wps += [Waypoint(*goal, y) for y in yaw_steps(yaw0, yaw1, strategy.rot, yaw_step_rad)]
    return wps


class WaypointSequence:
    """Passes intermediate waypoints within (pass_dist_m, pass_yaw_rad); the last one needs
    the target-reached rule. ``update(state, now) -> Waypoint | None`` (None = done)."""

    def __init__(self, waypoints: list[Waypoint], final: TargetConfig, pass_dist_m: float,
                 pass_yaw_rad: float) -> None:
        if not waypoints:
            raise ValueError("a task needs at least one waypoint")
        self.waypoints = list(waypoints)
        self.index = 0
        self.pass_dist_m, self.pass_yaw_rad = pass_dist_m, pass_yaw_rad
        self.rule = TargetReachedRule(final)
        self.rule.reset(self.waypoints[-1])

    @property
    def current(self) -> Waypoint:
        return self.waypoints[self.index]

    @property
    def goal(self) -> Waypoint:
        return self.waypoints[-1]

    def turned(self, state: FilterState) -> bool:
        """At the last waypoint's yaw (within ``pass_yaw_rad``) by the fused yaw alone: how a
        blind turn ends (the target-reached rule also wants good tracking)."""
        return (self.index == len(self.waypoints) - 1
                and abs(wrap(state.yaw - self.goal.yaw)) < self.pass_yaw_rad)

    @property
    def is_turn(self) -> bool:
        """A turn on the spot: every waypoint at the first one's position (within 5 cm)."""
        p0 = self.waypoints[0].position
        return all(float(np.linalg.norm(w.position - p0)) < 0.05 for w in self.waypoints)

    def update(self, state: FilterState, now_ns: int) -> Waypoint | None:
        last = len(self.waypoints) - 1
        while self.index < last and self._passed(state, self.current):
            self.index += 1
        if self.index == last and self.rule.update(state, now_ns) is not None:
            return None
        return self.current

    def _passed(self, state: FilterState, wp: Waypoint) -> bool:
        d = float(np.linalg.norm(state.position - wp.position))
        return d < self.pass_dist_m and abs(wrap(state.yaw - wp.yaw)) < self.pass_yaw_rad
