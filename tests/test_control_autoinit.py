"""autoInit (tum_ardrone): phases, keyframe requests, retries with alternating direction,
failure after the last attempt (the closed loop is the mission's own: test_control_closed_loop)."""

from __future__ import annotations

import math

import pytest

from _states import make_state
from monoexplore.control.autoinit import (
    TRANSITIONS,
    AutoInit,
    HoldPosition,
    Phase,
    ResetSlam,
    SendCommand,
    SlamStatus,
    StepStatus,
    Takeoff,
)
from monoexplore.control.config import AutoInitConfig

S_NS = 1_000_000_000


class Driver:
    """Feeds AutoInit a height that follows its climb commands (1.5 m/s per unit)."""

    def __init__(self, cfg: AutoInitConfig | None = None) -> None:
        self.ai = AutoInit(cfg)
        self.t, self.z, self.yaw, self.actions, self.phases = 0.0, 1.0, 0.0, [], []

    def step(self, slam: SlamStatus, dt: float = 0.05):
        out = self.ai.update(int(self.t * S_NS), make_state(pos=(0.0, 0.0, self.z), yaw=self.yaw),
                             slam)
        self.actions += [a for a in out.actions if not isinstance(a, SendCommand | HoldPosition)]
        for a in out.actions:
            if isinstance(a, SendCommand):
                self.z += 1.5 * a.cmd.linear_z * dt
            if isinstance(a, HoldPosition):
                self.z += max(-0.02, min(0.02, a.target.z - self.z))
                err = math.remainder(a.target.yaw - self.yaw, math.tau)
                self.yaw = math.remainder(self.yaw + max(-0.03, min(0.03, err)), math.tau)
        if not self.phases or self.phases[-1] is not self.ai.phase:
            self.phases.append(self.ai.phase)
        self.t += dt
        return out

    def until(self, phase: Phase, slam: SlamStatus, max_s: float = 30.0):
        while self.ai.phase is not phase and self.t < max_s:
            self.step(slam)
        assert self.ai.phase is phase, (self.ai.phase, self.phases)


def test_happy_path_climbs_waits_for_tracking_then_moves_vertically() -> None:
    d = Driver()
    d.until(Phase.CLIMBING, SlamStatus.INITIALISING)
    assert d.actions == [Takeoff(), ResetSlam()]  # the initialiser is automatic: no keyframes
    assert d.t >= 4.0 + 1.0  # rise time + first keyframe delay
    d.until(Phase.WAIT_SECOND, SlamStatus.INITIALISING)
    assert d.z - 1.0 >= 0.6 and d.actions == [Takeoff(), ResetSlam()]  # climbed from 1.0 m
    d.until(Phase.SCALE_AWAY, SlamStatus.TRACKING)
    d.until(Phase.DONE, SlamStatus.TRACKING)
    assert d.phases == [Phase.RISING, Phase.WAIT_FIRST, Phase.CLIMBING, Phase.SETTLING,
                        Phase.WAIT_SECOND, Phase.SCALE_AWAY, Phase.SCALE_BACK, Phase.DONE]
    assert d.step(SlamStatus.TRACKING).status is StepStatus.DONE


def test_failed_initialisation_retries_in_the_other_direction() -> None:
    d = Driver()
    d.until(Phase.WAIT_SECOND, SlamStatus.INITIALISING)
    d.until(Phase.TURNING, SlamStatus.INITIALISING)  # the second keyframe never tracks
    assert d.ai.attempts == 1 and not d.ai.going_up and d.actions[-1] == ResetSlam()
    d.until(Phase.WAIT_FIRST, SlamStatus.INITIALISING)
    z_before = d.z
    d.until(Phase.SETTLING, SlamStatus.INITIALISING)
    assert d.z < z_before - 0.5  # this time down (0.6 m)


def test_a_retry_first_turns_a_quarter_turn_on_the_spot() -> None:
    d = Driver()
    d.until(Phase.WAIT_SECOND, SlamStatus.INITIALISING)
    d.until(Phase.TURNING, SlamStatus.INITIALISING)
    out = d.step(SlamStatus.INITIALISING)
    hold = [a for a in out.actions if isinstance(a, HoldPosition)]
    assert hold and hold[0].target.yaw == pytest.approx(math.pi / 2)
    assert (hold[0].target.x, hold[0].target.y) == (0.0, 0.0)  # no translation
    d.until(Phase.WAIT_FIRST, SlamStatus.INITIALISING)
    assert abs(d.yaw - math.pi / 2) < AutoInitConfig().turn_tolerance_rad
    d.until(Phase.TURNING, SlamStatus.INITIALISING)  # fails again: the next quarter
    d.step(SlamStatus.INITIALISING)
    assert d.ai._turn_goal.yaw == pytest.approx(math.pi, abs=0.2)


def test_without_a_retry_turn_it_tries_the_same_view_again() -> None:
    d = Driver(AutoInitConfig(retry_turn_rad=0.0))
    d.until(Phase.WAIT_SECOND, SlamStatus.INITIALISING)
    d.until(Phase.CLIMBING, SlamStatus.INITIALISING)
    assert Phase.TURNING not in d.phases and d.ai.attempts == 1 and d.yaw == 0.0


def test_airborne_start_resets_the_slam_without_a_take_off() -> None:
    d = Driver()
    d.ai = AutoInit(airborne=True)
    d.until(Phase.CLIMBING, SlamStatus.INITIALISING)
    assert d.actions == [ResetSlam()]
    assert d.phases == [Phase.WAIT_FIRST, Phase.CLIMBING]
    assert d.t < 1.5  # no rise time: it is already flying


def test_gives_up_after_the_last_attempt() -> None:
    d = Driver(AutoInitConfig(max_attempts=2))
    out = None
    for _ in range(2000):
        out = d.step(SlamStatus.LOST)  # the SLAM never even starts initialising
        if out.status is not StepStatus.RUNNING:
            break
    assert out.status is StepStatus.FAILED and d.ai.phase is Phase.FAILED
    assert d.ai.update(0, make_state(), SlamStatus.TRACKING).status is StepStatus.FAILED


def test_stays_within_the_height_limits() -> None:
    d = Driver(AutoInitConfig(max_height_m=1.4, min_height_m=0.3))
    d.until(Phase.SETTLING, SlamStatus.INITIALISING)
    assert d.z < 1.0  # 1.0 + 0.6 would exceed the ceiling limit: it went down instead


def test_every_transition_is_declared() -> None:
    assert (Phase.START, next(iter(TRANSITIONS))[1]) in TRANSITIONS
    assert all(nxt in Phase for nxt, _ in TRANSITIONS.values())


def test_every_action_autoinit_can_ask_for_is_one_the_mission_carries_out() -> None:
    """Issue 12: autoInit asked for keyframes (PTAM's space bar) that the mission's loop
    silently ignored; every action of the union must be executed by the mission's
    initialising step (and every transition's one-off actions belong to the union)."""
    import inspect
    import typing

    from monoexplore.control import autoinit
    from monoexplore.mission.executive import MissionExecutive

    handled = inspect.getsource(MissionExecutive._initialising)
    kinds = typing.get_args(autoinit.Action)
    assert {k.__name__ for k in kinds} == {"Takeoff", "SendCommand", "HoldPosition",
                                           "ResetSlam"}
    for k in kinds:
        assert f"isinstance(a, {k.__name__})" in handled, k
    assert all(isinstance(a, kinds) for _, once in TRANSITIONS.values() for a in once)
