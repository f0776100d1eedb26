"""Room specs: ``gen:N`` names the generated room of seed N wherever a room is taken, and
:func:`expand_room_specs` turns command-line lists such as ``gen:1-20,airlab`` into one
spec per room."""

from __future__ import annotations

import re
from collections.abc import Iterable

from monoexplore.errors import RoomError

GEN_PREFIX = "gen:"
MAX_EXPANDED_ROOMS = 10_000
_SEED = re.compile(r"[0-9]+", re.ASCII)
_RANGE = re.compile(r"([0-9]+)-([0-9]+)", re.ASCII)


def is_gen_spec(spec: object) -> bool:
    return isinstance(spec, str) and spec.startswith(GEN_PREFIX)


def parse_gen_spec(spec: str) -> int:
    """The seed of ``gen:N`` (N a non-negative integer); RoomError("file", ...) otherwise."""
    body = spec[len(GEN_PREFIX) :] if is_gen_spec(spec) else None
    if body is not None and _RANGE.fullmatch(body):
        raise RoomError("file", "a range names several rooms; give one seed (gen:N), or "
                        "expand the list with expand_room_specs", spec)  # fmt: skip
    if body is None or not _SEED.fullmatch(body):
        raise RoomError("file", "expected gen:N with N a non-negative integer seed (e.g. "
                        "gen:17)", spec)  # fmt: skip
    return _to_int(body, spec)


def expand_room_specs(specs: Iterable[str]) -> list[str]:
    """One spec per room, in order: every item is split on commas; ``gen:A-B`` becomes
    ``gen:A``, ..., ``gen:B``; a bare seed or range right after a ``gen:`` item continues it
    (``gen:1,4,9-11``; write ``./4`` for a file named 4); anything else (a built-in name, a
    path) is kept as it is. Raises RoomError for an empty item, a malformed ``gen:`` item,
    a range that runs backwards, or more than :data:`MAX_EXPANDED_ROOMS` generated rooms."""
    out: list[str] = []
    generated, in_gen = 0, False
    for item in (part.strip() for spec in specs for part in str(spec).split(",")):
        if not item:
            raise RoomError("file", "empty room spec in the list (two commas in a row?)",
                            ",".join(specs))  # fmt: skip
        if is_gen_spec(item) or _continues(item, in_gen):
            seeds = _seeds(item if is_gen_spec(item) else GEN_PREFIX + item)
            generated += len(seeds)
            if generated > MAX_EXPANDED_ROOMS:
                raise RoomError("file", f"more than {MAX_EXPANDED_ROOMS} generated rooms "
                                "requested; split the run", item)  # fmt: skip
            out += [f"{GEN_PREFIX}{s}" for s in seeds]
            in_gen = True
        else:
            out.append(item)
            in_gen = False
    return out


def _continues(item: str, in_gen: bool) -> bool:
    """Is ``item`` a bare seed or range continuing a ``gen:`` item?"""
    return in_gen and (_SEED.fullmatch(item) or _RANGE.fullmatch(item)) is not None


def _seeds(spec: str) -> range:
    body = spec[len(GEN_PREFIX) :]
    m = _RANGE.fullmatch(body)
    if m is None:
        if not _SEED.fullmatch(body):
            raise RoomError("file", "expected gen:N or gen:A-B with non-negative integers "
                            "(e.g. gen:17, gen:1-20)", spec)  # fmt: skip
        return range(_to_int(body, spec), _to_int(body, spec) + 1)
    lo, hi = _to_int(m.group(1), spec), _to_int(m.group(2), spec)
    if hi < lo:
        raise RoomError("file", f"range runs backwards ({lo} > {hi}); write gen:{hi}-{lo}",
                        spec)  # fmt: skip
    if hi - lo + 1 > MAX_EXPANDED_ROOMS:
        raise RoomError("file", f"range of {hi - lo + 1} rooms; at most {MAX_EXPANDED_ROOMS}",
                        spec)  # fmt: skip
    return range(lo, hi + 1)


def _to_int(digits: str, spec: str) -> int:
    try:
        return int(digits)
    except ValueError:  # more digits than Python converts (sys.get_int_max_str_digits)
        raise RoomError("file", "seed has too many digits", spec) from None
