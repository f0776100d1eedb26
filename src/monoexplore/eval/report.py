"""The run report ``report.json`` (DESIGN.md §4): one frozen, validated record per run, written
atomically, loaded strictly; and the benchmark summary (median and worst per room x strategy).

Every DESIGN §4 key is required and written; ``null`` only where the quantity does not exist
(no estimated occupied cell -> no occupied precision; SLAM never initialised -> no ATE...).
Extension keys (ours; always written, optional when reading so older reports still load, and
then ``null`` = not recorded):

* ``collision_events``: one entry per counted contact (:class:`Collision`): flight time, true
  position in the map frame, the room element touched (:class:`Surface`) and the mission state;
  ``collisions == len(collision_events)``.
* ``stop_reason``: why the mission stopped, in the mission's words (``no_frontier_left``,
  ``battery_reserve``...; the outcome's value when the mission gives none).
* ``unscaled_flight_s``: seconds flown toward exploration targets before the map's metric
  scale was established (``null``: the mission does not measure it).
* ``peak_rss_mb``: peak resident memory of the job (the process plus its finished children).
* ``flight_realtime_factor``: flight seconds per wall second of the flight loop alone (what
  ``realtime_factor`` meant before 16 Dec); ``realtime_factor`` and ``wall_time_s`` count the
  whole command, start-up to the report written.
* ``stage_cpu_ms_per_s``: CPU milliseconds per simulated second for each stage of the loop
  (:mod:`monoexplore.bus.profile`: physics and sensors, image transport, rendering, SLAM
  tracking, mapping and bundle adjustment, fusion, exploration, mission, control, recording,
  station, evaluation, other) and ``total``.
* ``ablation`` names a non-default perception or control variant such as
  ``"ground-truth perception"`` (``null`` for the real system); runs with different ablations
  are never summarised together.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import json
import math
import os
import tempfile
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from monoexplore.errors import MonoexploreError
from monoexplore.eval.metrics import max_curve_gap_s

CURVE_MAX_GAP_S = 10.0  # DESIGN §4: at least one coverage point per 10 s


class ReportError(MonoexploreError):
    """A run report is malformed; ``field`` names the offending key."""

    def __init__(self, field: str, message: str, source: str | None = None) -> None:
        self.field = field
        self.message = message
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}report key '{field}': {message}")


class Outcome(enum.StrEnum):
    COMPLETE = "complete"  # nothing left to explore
    BATTERY = "battery"
    TIME_LIMIT = "time_limit"
    CRASHED = "crashed"
    LOST = "lost"
    ABORTED = "aborted"


SURFACE_KINDS = ("wall", "obstacle", "floor", "ceiling", "unknown")
_SURFACE_KEYS = {"wall": "edge", "obstacle": "index", "unknown": "geom"}  # kind -> its detail


@dataclass(frozen=True)
class Surface:
    """What a collision touched: outline edge ``edge`` (``wall``), the room's obstacle
    ``index`` (``obstacle``), ``floor``, ``ceiling``, or ``unknown`` with the simulator's
    ``geom`` name (and the ``candidates`` it could not choose between, if any)."""

    kind: str
    edge: int | None = None
    index: int | None = None
    geom: str | None = None
    candidates: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind}
        detail = _SURFACE_KEYS.get(self.kind)
        if detail is not None:
            d[detail] = getattr(self, detail)
        if self.candidates:
            d["candidates"] = list(self.candidates)
        return d

    @classmethod
    def parse(cls, name: str, value: Any) -> Surface:
        if isinstance(value, Surface):
            value = value.to_dict()
        if not isinstance(value, Mapping):
            raise ReportError(name, f"expected an object with a 'kind', got {value!r}")
        kind = value.get("kind")
        if kind not in SURFACE_KINDS:
            raise ReportError(f"{name}.kind", f"{kind!r} is not one of {', '.join(SURFACE_KINDS)}")
        detail = _SURFACE_KEYS.get(kind)
        required = {"kind"} | ({detail} if detail else set())
        allowed = required | ({"candidates"} if kind == "unknown" else set())
        _check_keys(name, value, allowed, required)
        if detail is None:
            return cls(kind)
        if detail == "geom":
            cands = _as_list(f"{name}.candidates", value.get("candidates", []))
            return cls(kind, geom=_check_text(f"{name}.geom", value["geom"]),
                       candidates=tuple(_check_text(f"{name}.candidates", c) for c in cands))
        return cls(kind, **{detail: _check_count(f"{name}.{detail}", value[detail])})


@dataclass(frozen=True)
class Collision:
    """One counted contact (``collision_events`` entry). ``t_s``: flight time since take-off;
    ``position``: the true hull centre, map frame (DESIGN §1), m; ``mission_state``: the
    mission's state when it happened (``null`` if never sampled); ``impact_speed_mps``: the
    speed into the surface; ``crash``: the impact ended the flight."""

    t_s: float
    position: tuple[float, float, float]
    surface: Surface
    mission_state: str | None
    impact_speed_mps: float | None = None
    crash: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"t_s": self.t_s, "position": list(self.position),
                "surface": self.surface.to_dict(), "mission_state": self.mission_state,
                "impact_speed_mps": self.impact_speed_mps, "crash": self.crash}  # fmt: skip

    @classmethod
    def parse(cls, name: str, value: Any) -> Collision:
        if isinstance(value, Collision):
            value = value.to_dict()
        if not isinstance(value, Mapping):
            raise ReportError(name, f"expected an object, got {value!r}")
        _check_keys(name, value, _COLLISION_KEYS, _COLLISION_REQUIRED)
        speed = value.get("impact_speed_mps")
        crash = value.get("crash", False)
        if not isinstance(crash, bool):
            raise ReportError(f"{name}.crash", f"expected true or false, got {crash!r}")
        state = value["mission_state"]
        return cls(
            t_s=_check_number(f"{name}.t_s", value["t_s"], False),
            position=_as_point(f"{name}.position", value["position"]),
            surface=Surface.parse(f"{name}.surface", value["surface"]),
            mission_state=None if state is None else _check_text(f"{name}.mission_state", state),
            impact_speed_mps=None if speed is None else _check_number(
                f"{name}.impact_speed_mps", speed, False),
            crash=crash)  # fmt: skip


_COLLISION_KEYS = {"t_s", "position", "surface", "mission_state", "impact_speed_mps", "crash"}
_COLLISION_REQUIRED = {"t_s", "position", "surface", "mission_state"}


@dataclass(frozen=True)
class RunReport:
    """DESIGN §4, key for key (plus ``ablation``). Validated on construction."""

    room: str
    seed: int
    strategy: str
    outcome: Outcome
    flight_time_s: float
    wall_time_s: float
    realtime_factor: float | None
    coverage: float | None
    coverage_curve: tuple[tuple[float, float], ...]
    free_precision: float | None
    occupied_precision: float | None
    occupied_recall: float | None
    collisions: int | None
    min_clearance_m: float | None
    path_length_m: float | None
    tracking_losses: int
    recoveries: int
    ate_rmse_m: float | None
    scale_error: float | None
    slam_track_ms_p50: float | None
    planner_ms_p50: float | None
    keyframes: int
    map_points: int
    collision_events: tuple[Collision, ...] | None = None
    stop_reason: str | None = None
    unscaled_flight_s: float | None = None
    peak_rss_mb: float | None = None
    flight_realtime_factor: float | None = None
    stage_cpu_ms_per_s: Mapping[str, float] | None = None
    #: (issue 14) the faults injected into the run (``faults.inject``): each {fault, at_s,
    #: duration_s, strength}; [] for a run without, None in reports written before the key
    faults: tuple[Mapping[str, Any], ...] | None = None
    #: (issue 14) the worker processes of the run (bundle adjustment, rendering): each
    #: {worker, deaths, restarts, ...} with what became of a dead one (``in_process``: the
    #: adjustment went on in the mission's process; ``camera_dead``: no render worker left);
    #: [] when the run had none, None in reports written before the key
    workers: tuple[Mapping[str, Any], ...] | None = None
    #: (issue 15) what the run was scored against: ``simulator`` (its ground truth),
    #: ``floor_plan`` (the map against a room file; no true trajectory: collisions, clearance,
    #: path length, ATE and scale error null), ``floor_plan+truth_log`` (``monoexplore
    #: score --truth``), ``none`` (a hardware flight without a room file: every
    #: ground-truth figure null); None in reports written before the key
    scoring: str | None = None
    ablation: str | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(f.name, getattr(self, f.name)))
        if self.scoring is not None and self.scoring not in SCORINGS:
            raise ReportError("scoring", f"{self.scoring!r} is not one of {', '.join(SCORINGS)}")
        if self.recoveries > self.tracking_losses:
            raise ReportError("recoveries", f"{self.recoveries} > tracking_losses")
        events = self.collision_events
        if events is not None and len(events) != (self.collisions or 0):
            raise ReportError("collision_events",
                              f"{len(events)} entries but collisions = {self.collisions}")
        if self.coverage is None and self.coverage_curve:
            raise ReportError("coverage_curve", "points without a coverage (no floor plan)")
        if self.coverage is not None:  # a run without a floor plan has no curve
            _check_curve(self.coverage_curve, self.flight_time_s)

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["outcome"] = str(self.outcome)
        d["coverage_curve"] = [list(p) for p in self.coverage_curve]
        events = self.collision_events
        d["collision_events"] = None if events is None else [e.to_dict() for e in events]
        st = self.stage_cpu_ms_per_s
        d["stage_cpu_ms_per_s"] = None if st is None else dict(st)
        d["faults"] = None if self.faults is None else [dict(f) for f in self.faults]
        d["workers"] = None if self.workers is None else [dict(w) for w in self.workers]
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> RunReport:
        """Strict: every DESIGN §4 key present, no unknown key, values checked (the extension
        keys may be missing: a report written before they existed)."""
        if not isinstance(data, Mapping):
            got = type(data).__name__
            raise ReportError("<root>", f"expected a JSON object, got {got}", source)
        missing = [k for k in REQUIRED_KEYS if k not in data]
        if missing:
            raise ReportError(missing[0], f"missing (all missing: {', '.join(missing)})", source)
        unknown = sorted(set(data) - set(ALL_KEYS))
        if unknown:
            raise ReportError(unknown[0], f"unknown key(s): {', '.join(unknown)}", source)
        try:
            return cls(**dict(data))
        except ReportError as exc:
            raise ReportError(exc.field, exc.message, source) from None


#: the values of ``RunReport.scoring``
SCORINGS = ("simulator", "floor_plan", "floor_plan+truth_log", "none")
ALL_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RunReport))
REQUIRED_KEYS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(RunReport) if f.default is dataclasses.MISSING)
EXTENSION_KEYS: tuple[str, ...] = tuple(k for k in ALL_KEYS if k not in REQUIRED_KEYS)
_HINTS = typing.get_type_hints(RunReport)
_UNIT_INTERVAL = {"coverage", "free_precision", "occupied_precision", "occupied_recall"}


def _check_field(name: str, value: Any) -> Any:
    """One key's value, type- and range-checked (ints are not bools, floats are finite)."""
    if name == "coverage_curve":
        return _as_curve(name, value)
    if name == "stage_cpu_ms_per_s":
        return None if value is None else _as_stage_table(name, value)
    if name == "faults":
        return None if value is None else tuple(
            _as_fault(f"{name}[{i}]", f) for i, f in enumerate(_as_list(name, value)))
    if name == "workers":
        return None if value is None else tuple(
            _as_worker(f"{name}[{i}]", w) for i, w in enumerate(_as_list(name, value)))
    if name == "collision_events":
        return None if value is None else tuple(
            Collision.parse(f"{name}[{i}]", e) for i, e in enumerate(_as_list(name, value)))
    hint = _HINTS[name]
    nullable = typing.get_origin(hint) in (typing.Union, types.UnionType)
    base = next(a for a in typing.get_args(hint) if a is not type(None)) if nullable else hint
    if value is None:
        if nullable:
            return None
        raise ReportError(name, "must not be null")
    if base is Outcome:
        try:
            return Outcome(value)
        except ValueError:
            allowed = ", ".join(str(o) for o in Outcome)
            raise ReportError(name, f"{value!r} is not one of {allowed}") from None
    if base is str:
        return _check_text(name, value)
    if base is int:
        return _check_count(name, value)
    if base is float:
        return _check_number(name, value, unit=name in _UNIT_INTERVAL)
    raise AssertionError(f"RunReport.{name}: no check for {hint}")  # a new key needs one


def _as_fault(name: str, value: Any) -> types.MappingProxyType:
    """One injected fault: {fault: name, at_s, duration_s, strength} (numbers finite)."""
    keys = {"fault", "at_s", "duration_s", "strength"}
    if not isinstance(value, Mapping) or set(value) != keys:
        raise ReportError(name, f"expected an object with keys {sorted(keys)}, got {value!r}")
    out = {"fault": _check_text(f"{name}.fault", value["fault"])}
    for k in ("at_s", "duration_s", "strength"):
        out[k] = _check_number(f"{name}.{k}", value[k], unit=False)
    return types.MappingProxyType(out)


def _as_worker(name: str, value: Any) -> types.MappingProxyType:
    """One worker process: {worker: name, deaths: int >= 0, restarts: int >= 0, and any
    booleans saying what became of it}."""
    if not isinstance(value, Mapping) or not {"worker", "deaths", "restarts"} <= set(value):
        raise ReportError(name, f"expected an object with worker, deaths, restarts, got "
                                f"{value!r}")
    out: dict[str, Any] = {"worker": _check_text(f"{name}.worker", value["worker"])}
    for k, v in value.items():
        if k == "worker":
            continue
        if k in ("deaths", "restarts"):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ReportError(f"{name}.{k}", f"expected an integer >= 0, got {v!r}")
        elif not isinstance(v, bool):
            raise ReportError(f"{name}.{k}", f"expected true or false, got {v!r}")
        out[_check_text(f"{name}.{k}", k)] = v
    return types.MappingProxyType(out)


def _as_stage_table(name: str, value: Any) -> types.MappingProxyType:
    """Stage name -> CPU ms per simulated second (finite, >= 0), read-only."""
    if not isinstance(value, Mapping) or not value:
        raise ReportError(name, f"expected an object of stage -> ms per s, got {value!r}")
    out = {_check_text(f"{name}.{k}", k): _check_number(f"{name}.{k}", v, unit=False)
           for k, v in value.items()}
    return types.MappingProxyType(out)


def _check_text(name: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ReportError(name, f"expected a non-empty string, got {value!r}")
    return value


def _check_count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ReportError(name, f"expected an integer, got {value!r}")
    if value < 0:
        raise ReportError(name, f"must be >= 0, got {value}")
    return value


def _as_list(name: str, value: Any) -> list[Any] | tuple[Any, ...]:
    if not isinstance(value, (list, tuple)):
        raise ReportError(name, f"expected a list, got {value!r}")
    return value


def _check_keys(name: str, value: Mapping[str, Any], allowed: set[str], required: set[str]
                ) -> None:
    missing = sorted(required - set(value))
    if missing:
        raise ReportError(f"{name}.{missing[0]}", "missing")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ReportError(f"{name}.{unknown[0]}", f"unknown key(s): {', '.join(unknown)}")


def _as_point(name: str, value: Any) -> tuple[float, float, float]:
    """Three finite numbers (a position: negative is fine)."""
    ok = isinstance(value, (list, tuple)) and len(value) == 3 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        for v in value)
    if not ok:
        raise ReportError(name, f"expected [x, y, z], three finite numbers, got {value!r}")
    x, y, z = (float(v) for v in value)
    return (x, y, z)


def _check_number(name: str, value: Any, unit: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ReportError(name, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise ReportError(name, f"must be a finite number >= 0, got {value!r}")
    if unit and v > 1:
        raise ReportError(name, f"must be in [0, 1], got {value!r}")
    return v


def _as_curve(name: str, value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, (list, tuple)):
        raise ReportError(name, f"expected a list of [flight_time_s, coverage], got {value!r}")
    out = []
    for i, p in enumerate(value):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise ReportError(f"{name}[{i}]", f"expected [flight_time_s, coverage], got {p!r}")
        out.append((_check_number(f"{name}[{i}]", p[0], False),
                    _check_number(f"{name}[{i}]", p[1], True)))  # fmt: skip
    return tuple(out)


def _check_curve(curve: tuple[tuple[float, float], ...], flight_time_s: float) -> None:
    ts = [t for t, _ in curve]
    if any(b < a for a, b in itertools.pairwise(ts)):
        raise ReportError("coverage_curve", "flight times must not decrease")
    if ts and ts[-1] > flight_time_s + 1e-6:
        raise ReportError("coverage_curve", f"point at {ts[-1]} s after flight_time_s")
    gap = max_curve_gap_s(curve, flight_time_s)
    if gap > CURVE_MAX_GAP_S + 1e-6:
        raise ReportError(
            "coverage_curve", f"{gap:.1f} s without a point (DESIGN §4: at least one per 10 s)"
        )


# --- files -----------------------------------------------------------------------------------
def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename it over ``path``:
    a reader (or a kill) sees the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_report(report: RunReport, path: str | Path) -> Path:
    """``report.json``, atomically (see :func:`atomic_write`)."""
    text = json.dumps(report.to_dict(), indent=2, allow_nan=False)
    return atomic_write(path, text + "\n")


def load_report(path: str | Path) -> RunReport:
    """Read and validate a ``report.json``; any problem is a :class:`ReportError`."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReportError("<file>", "no such file", str(p)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReportError("<file>", f"not valid JSON ({exc})", str(p)) from None
    return RunReport.from_dict(data, source=str(p))


def find_reports(root: str | Path) -> list[Path]:
    """Every ``report.json`` below ``root``, sorted."""
    return sorted(Path(root).rglob("report.json"))


# --- the summary table -------------------------------------------------------------------------
class Better(enum.Enum):
    HIGHER = "higher"  # worst = min
    LOWER = "lower"  # worst = max


# Which way is good, for every numeric key (costs such as time, path and map size: lower).
SUMMARY_METRICS: dict[str, Better] = {
    "coverage": Better.HIGHER,
    "free_precision": Better.HIGHER,
    "occupied_precision": Better.HIGHER,
    "occupied_recall": Better.HIGHER,
    "collisions": Better.LOWER,
    "min_clearance_m": Better.HIGHER,
    "tracking_losses": Better.LOWER,
    "recoveries": Better.HIGHER,
    "ate_rmse_m": Better.LOWER,
    "scale_error": Better.LOWER,
    "unscaled_flight_s": Better.LOWER,
    "flight_time_s": Better.LOWER,
    "path_length_m": Better.LOWER,
    "wall_time_s": Better.LOWER,
    "realtime_factor": Better.HIGHER,
    "slam_track_ms_p50": Better.LOWER,
    "planner_ms_p50": Better.LOWER,
    "keyframes": Better.LOWER,
    "map_points": Better.LOWER,
    "peak_rss_mb": Better.LOWER,
    "flight_realtime_factor": Better.HIGHER,
}
TABLE_COLUMNS = (
    "coverage", "free_precision", "occupied_precision", "occupied_recall", "collisions",
    "min_clearance_m", "tracking_losses", "ate_rmse_m", "scale_error", "unscaled_flight_s",
    "flight_time_s",
)  # fmt: skip


@dataclass(frozen=True)
class MetricSummary:
    median: float | None
    worst: float | None
    n: int  # runs with a value (null values are left out)


@dataclass(frozen=True)
class GroupSummary:
    room: str
    strategy: str
    ablation: str | None
    runs: int
    outcomes: tuple[tuple[str, int], ...]
    metrics: Mapping[str, MetricSummary]


def median(values: list[float]) -> float:
    s, n = sorted(values), len(values)
    return s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2


def summarize_metric(values: Iterable[float | None], better: Better) -> MetricSummary:
    """Median and worst of the non-null values (``None`` for both if there are none)."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return MetricSummary(None, None, 0)
    return MetricSummary(median(v), min(v) if better is Better.HIGHER else max(v), len(v))


def summarize(
    reports: Iterable[RunReport], metrics: Mapping[str, Better] | None = None
) -> list[GroupSummary]:
    """One row per (room, strategy, ablation), sorted: run count, outcome counts, and the median
    and worst of each metric (``worst`` = min where higher is better, max where lower is)."""
    metrics = SUMMARY_METRICS if metrics is None else metrics
    unknown = sorted(set(metrics) - set(ALL_KEYS))
    if unknown:
        raise ReportError(unknown[0], "not a report key, cannot be summarised")
    groups: dict[tuple[str, str, str | None], list[RunReport]] = {}
    for r in reports:
        groups.setdefault((r.room, r.strategy, r.ablation), []).append(r)
    out = []
    for (room, strategy, ablation), runs in sorted(groups.items(), key=lambda kv: _key(kv[0])):
        counts = {str(o): sum(r.outcome is o for r in runs) for o in Outcome}
        stats = {m: summarize_metric((getattr(r, m) for r in runs), b) for m, b in metrics.items()}
        outcomes = tuple((k, v) for k, v in counts.items() if v)
        out.append(GroupSummary(room, strategy, ablation, len(runs), outcomes, stats))
    return out


def _key(k: tuple[str, str, str | None]) -> tuple[str, str, str]:
    return (k[0], k[1], k[2] or "")


def summary_to_dict(groups: list[GroupSummary]) -> dict[str, Any]:
    """JSON-able form of :func:`summarize`'s rows."""
    return {"groups": [
        {"room": g.room, "strategy": g.strategy, "ablation": g.ablation, "runs": g.runs,
         "outcomes": dict(g.outcomes),
         "metrics": {m: dataclasses.asdict(s) for m, s in g.metrics.items()}}
        for g in groups
    ]}  # fmt: skip


def _fmt(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v:.0f}" if float(v).is_integer() and abs(v) >= 1 else f"{v:.3g}"


def summary_markdown(groups: list[GroupSummary], columns: Iterable[str] = TABLE_COLUMNS) -> str:
    """A Markdown table, one row per group; each metric cell is ``median (worst)``."""
    cols = [c for c in columns if not groups or c in groups[0].metrics]
    head = ["room", "strategy", "ablation", "runs", "outcomes", *cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in groups:
        outcomes = ", ".join(f"{k} {v}" for k, v in g.outcomes)
        cells = [f"{_fmt(g.metrics[c].median)} ({_fmt(g.metrics[c].worst)})" for c in cols]
        row = [g.room, g.strategy, g.ablation or "–", str(g.runs), outcomes, *cells]
        lines.append("| " + " | ".join(row) + " |")
    note = "\nEach metric: median (worst) over the runs; worst = min where higher is better.\n"
    return "\n".join(lines) + "\n" + note


def write_summary(groups: list[GroupSummary], out_dir: str | Path) -> tuple[Path, Path]:
    """``summary.json`` and ``summary.md`` in ``out_dir`` (atomically)."""
    out = Path(out_dir)
    j = atomic_write(out / "summary.json", json.dumps(summary_to_dict(groups), indent=2))
    return j, atomic_write(out / "summary.md", summary_markdown(groups))


__all__ = [
    "ALL_KEYS",
    "EXTENSION_KEYS",
    "REQUIRED_KEYS",
    "SUMMARY_METRICS",
    "SURFACE_KINDS",
    "Better",
    "Collision",
    "GroupSummary",
    "MetricSummary",
    "Outcome",
    "ReportError",
    "RunReport",
    "Surface",
    "atomic_write",
    "find_reports",
    "load_report",
    "summarize",
    "summary_markdown",
    "summary_to_dict",
    "write_report",
    "write_summary",
]
