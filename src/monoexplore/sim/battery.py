"""AR.Drone 2.0 battery: 1000 mAh 3-cell LiPo, about 10-14 min of flight (thesis §4.1.1).

Charge is a percentage that drains linearly with time: at the hover rate while the motors run
(a little faster when tilting or climbing hard) and at a trickle while idle. Nothing happens at a
"reserve" level: deciding to come home early is the autonomy stack's job; the only automatic
action is the AR.Drone's own forced landing at ``forced_landing_pct`` (~0 %).
"""

from __future__ import annotations

from dataclasses import dataclass

from monoexplore.errors import ConfigError


@dataclass(frozen=True)
class BatteryConfig:
    initial_pct: float = 100.0
    hover_endurance_s: float = 660.0  # a full battery hovers 11 min
    maneuver_extra_fraction: float = 0.15  # drain x1.15 at full tilt / full climb
    idle_drain_pct_per_s: float = 0.002  # motors off: ~14 h from full
    forced_landing_pct: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 <= self.initial_pct <= 100.0:
            raise ConfigError(f"battery.initial_pct must be in [0, 100], got {self.initial_pct}")
        if not self.hover_endurance_s > 0.0:
            raise ConfigError(
                f"battery.hover_endurance_s must be positive, got {self.hover_endurance_s}"
            )
        if self.maneuver_extra_fraction < 0.0 or self.idle_drain_pct_per_s < 0.0:
            raise ConfigError("battery drain rates must be >= 0")
        if not 0.0 <= self.forced_landing_pct < 100.0:
            raise ConfigError(
                f"battery.forced_landing_pct must be in [0, 100), got {self.forced_landing_pct}"
            )


def battery_drain_pct_per_s(cfg: BatteryConfig, motors_on: bool, effort: float) -> float:
    """Drain rate: ``100 / T_hover * (1 + k * effort)`` flying (effort in [0, 1]), else idle."""
    if not motors_on:
        return cfg.idle_drain_pct_per_s
    e = min(1.0, max(0.0, effort))
    return 100.0 / cfg.hover_endurance_s * (1.0 + cfg.maneuver_extra_fraction * e)


class Battery:
    """Charge state; :meth:`step` once per physics step."""

    def __init__(self, config: BatteryConfig) -> None:
        self.config = config
        self.pct = config.initial_pct

    @property
    def empty(self) -> bool:
        """At or below the forced-landing level: the firmware lands and refuses take-off."""
        return self.pct <= self.config.forced_landing_pct

    def step(self, dt_s: float, motors_on: bool, effort: float) -> None:
        rate = battery_drain_pct_per_s(self.config, motors_on, effort)
        self.pct = max(0.0, self.pct - rate * dt_s)
