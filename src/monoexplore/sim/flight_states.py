"""The AR.Drone's own flight-state machine as an explicit transition table.

States are :class:`monoexplore.messages.FlightState` (what navdata reports); events are what the
firmware reacts to: user requests (take off, land, emergency), the command stream (move / hover),
and physical facts (take-off height reached, touchdown, a hard impact, an empty battery).
A ``(state, event)`` pair that is not in :data:`TRANSITIONS` is illegal and refused.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

from monoexplore.messages import FlightState


class FlightEvent(enum.Enum):
    TAKEOFF = "takeoff"
    LAND = "land"
    EMERGENCY = "emergency"
    CLIMB_DONE = "climb_done"
    MOVE = "move"
    HOVER = "hover"
    TOUCHDOWN = "touchdown"
    CRASH = "crash"
    BATTERY_EMPTY = "battery_empty"


_S, _E = FlightState, FlightEvent
_FLYING = (_S.TAKING_OFF, _S.HOVERING, _S.FLYING)
_MOTORS_ON = (*_FLYING, _S.LANDING)

TRANSITIONS: Mapping[tuple[FlightState, FlightEvent], FlightState] = MappingProxyType(
    {
        (_S.LANDED, _E.TAKEOFF): _S.TAKING_OFF,
        (_S.TAKING_OFF, _E.CLIMB_DONE): _S.HOVERING,
        (_S.HOVERING, _E.MOVE): _S.FLYING,
        (_S.FLYING, _E.HOVER): _S.HOVERING,
        **{(s, _E.LAND): _S.LANDING for s in _FLYING},
        **{(s, _E.BATTERY_EMPTY): _S.LANDING for s in _FLYING},
        (_S.LANDING, _E.TOUCHDOWN): _S.LANDED,
        **{(s, _E.EMERGENCY): _S.EMERGENCY for s in _MOTORS_ON},
        (_S.EMERGENCY, _E.TOUCHDOWN): _S.LANDED,
        **{(s, _E.CRASH): _S.CRASHED for s in _MOTORS_ON},
    }
)

#: Motors running: the inner controller flies the drone.
MOTORS_ON = frozenset(_MOTORS_ON)
#: States that count as flight time (take-off to touchdown, including an emergency fall).
IN_FLIGHT = frozenset((*_MOTORS_ON, _S.EMERGENCY))
#: States in which resting on a surface below is expected, not a collision.
SUPPORT_EXPECTED = frozenset((_S.LANDED, _S.TAKING_OFF, _S.LANDING))


def next_flight_state(state: FlightState, event: FlightEvent) -> FlightState | None:
    """The state after ``event`` in ``state``, or ``None`` if the transition is illegal."""
    return TRANSITIONS.get((state, event))
