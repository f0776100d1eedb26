"""Closed loop on the synthetic drone: StateEstimator + PID + mission steps, with a fake SLAM
that initialises on its own, as ours does, once autoInit has moved the drone (the climb)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from _synth_drone import MS, SynthConfig, SynthDrone, feed
from monoexplore.control import AutoInit, PidController, SlamStatus, StepStatus, Waypoint
from monoexplore.control.autoinit import HoldPosition, ResetSlam, SendCommand
from monoexplore.fusion import FusionConfig, StateEstimator, TrackingQuality
from monoexplore.messages import CmdVel


@dataclass
class FakeSlam:
    """An automatic initialiser, like ours (slam/initializer.py): after a reset it takes the
    drone's position as its reference, renews it every ``window_s`` (our initialiser's
    ``init_max_frames``), and has a map once the drone has moved ``min_baseline_m`` from the
    reference within the window (the climb of autoInit gives that baseline)."""

    drone: SynthDrone | None = None
    min_baseline_m: float = 0.2
    window_s: float = 3.0
    status: SlamStatus = SlamStatus.INITIALISING
    blind: list[tuple[float, float]] = field(default_factory=list)  # forced vision loss
    _ref: tuple[float, np.ndarray] | None = None
    map_id: int = 0

    def quality(self, t_s: float) -> TrackingQuality:
        if self.status is not SlamStatus.TRACKING:
            return TrackingQuality.LOST
        if any(a <= t_s < b for a, b in self.blind):
            return TrackingQuality.LOST
        return TrackingQuality.GOOD

    def observe(self, t_s: float) -> None:
        """One frame: initialise from the reference once the baseline is there."""
        if self.status is not SlamStatus.INITIALISING:
            return
        p = self.drone.x[:3].copy()
        if self._ref is None or t_s - self._ref[0] > self.window_s:
            self._ref = (t_s, p)
        elif np.linalg.norm(p - self._ref[1]) >= self.min_baseline_m:
            self.status = SlamStatus.TRACKING

    def reset(self) -> None:
        self._ref, self.status = None, SlamStatus.INITIALISING
        self.map_id += 1


class Loop:
    """One control tick every ``dt`` (default 20 ms): spin the drone, feed the estimator,
    run the current mission step or the PID, send the command."""

    def __init__(self, sc: SynthConfig, fusion: FusionConfig, dt_ms: int = 20) -> None:
        self.slam = FakeSlam()
        sc.vision = lambda t: self.slam.quality(t)
        self.drone = SynthDrone(sc)
        self.slam.drone = self.drone
        self.est = StateEstimator(fusion)
        self.pid = PidController()
        self.dt_ns = dt_ms * MS
        self.events: list = []
        self.log: list[tuple[int, np.ndarray, np.ndarray]] = []  # (t, estimate, truth)

    @property
    def now(self) -> int:
        return self.drone.t_ns

    def tick(self, cmd: CmdVel) -> None:
        self.slam.observe(self.now * 1e-9)
        self.drone.send(cmd)
        self.est.on_cmd(cmd, self.now)
        self.events += feed(self.est, self.drone.spin(self.dt_ns))

    def state(self):
        return self.est.predicted_state(self.now)

    def run_autoinit(self, step: AutoInit, max_s: float = 60.0) -> StepStatus:
        for _ in range(int(max_s * 1e9 / self.dt_ns)):
            out = step.update(self.now, self.state(), self.slam.status)
            cmd = CmdVel()
            for a in out.actions:
                if isinstance(a, ResetSlam):
                    self.slam.reset()
                elif isinstance(a, SendCommand):
                    cmd = a.cmd
                elif isinstance(a, HoldPosition):
                    if self.pid.target != a.target:
                        self.pid.set_target(a.target, self.now)
                    cmd = self.pid.update(self.state(), self.now)
            if out.status is not StepStatus.RUNNING:
                return out.status
            self.tick(cmd)
        return StepStatus.FAILED

    def fly_to(self, wp: Waypoint, seconds: float, rule=None) -> list:
        """Hold ``wp`` for ``seconds``; returns the (t, estimated, true) positions."""
        self.pid.set_target(wp, self.now)
        if rule is not None:
            rule.reset(wp)
        out = []
        for _ in range(int(seconds * 1e9 / self.dt_ns)):
            st = self.state()
            if rule is not None and (ev := rule.update(self.est.current_state(self.now),
                                                       self.now)):
                self.events.append(ev)
            self.tick(self.pid.update(st, self.now))
            cur = self.est.current_state(self.now)
            out.append((cur.stamp_ns, cur.position.copy(),
                        self.drone.truth_at(cur.stamp_ns)[:3].copy()))
        return out
