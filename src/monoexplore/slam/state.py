"""The SLAM's state machine as an explicit transition table, and the per-frame quality rule.

Outcomes of one frame move the state; each transition may emit events (one LOST per loss, one
RELOCALISED per recovery)."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

from monoexplore.slam.types import SlamEvent, SlamState, TrackingQuality


class Outcome(enum.Enum):
    INIT_PENDING = "init_pending"
    INIT_DONE = "init_done"
    TRACKED = "tracked"  # GOOD or POOR
    BAD = "bad"  # a LOST-quality frame, not yet enough of them to declare the loss
    LOSS = "loss"  # lost_after_bad_frames bad frames in a row
    RELOC_OK = "reloc_ok"
    RELOC_FAIL = "reloc_fail"
    REINIT_DONE = "reinit_done"  # lost too long: a new map was initialised instead


_S, _O, _E = SlamState, Outcome, SlamEvent
TRANSITIONS: Mapping[tuple[SlamState, Outcome], tuple[SlamState, tuple[SlamEvent, ...]]]
TRANSITIONS = MappingProxyType({
    (_S.INITIALISING, _O.INIT_PENDING): (_S.INITIALISING, ()),
    (_S.INITIALISING, _O.INIT_DONE): (_S.TRACKING, (_E.INITIALISED,)),
    (_S.TRACKING, _O.TRACKED): (_S.TRACKING, ()),
    (_S.TRACKING, _O.BAD): (_S.TRACKING, ()),
    (_S.TRACKING, _O.LOSS): (_S.LOST, (_E.LOST,)),
    (_S.LOST, _O.RELOC_OK): (_S.TRACKING, (_E.RELOCALISED,)),
    (_S.LOST, _O.RELOC_FAIL): (_S.LOST, ()),
    (_S.LOST, _O.REINIT_DONE): (_S.TRACKING, (_E.REINITIALISED,)),
})


def transition(state: SlamState, outcome: Outcome) -> tuple[SlamState, tuple[SlamEvent, ...]]:
    try:
        return TRANSITIONS[(state, outcome)]
    except KeyError:
        raise ValueError(f"no SLAM transition from {state.value} on {outcome.value}") from None


def classify_quality(found: int, attempted: int, lost_ratio: float, good_ratio: float,
                     min_good: int, min_poor: int) -> TrackingQuality:
    """PTAM / tum_ardrone: ratio found/attempted above ``good_ratio`` (and enough points) is
    GOOD, below ``lost_ratio`` (or too few points) LOST, else POOR."""
    ratio = found / attempted if attempted else 0.0
    if ratio < lost_ratio or found < min_poor:
        return TrackingQuality.LOST
    if ratio >= good_ratio and found >= min_good:
        return TrackingQuality.GOOD
    return TrackingQuality.POOR
