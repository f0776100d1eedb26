"""``monoexplore bench explore``: the grid of missions rooms x strategies x seeds, each in its own
process (at most ``jobs`` at a time, at most one per core), with per-run reports, one row per run
(failed runs included: never dropped), aggregates per room x strategy, totals, and
coverage-curve plots per room.

A run that raised (an exception in the mission, a worker that was killed, an unreadable report)
still gets its row: ``outcome: "failed"``, the error text, null metrics. A null value prints as
``—`` and every aggregate says over how many runs it was taken and how many failed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing
import os
import re
import signal
import sys
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from monoexplore.errors import ConfigError
from monoexplore.eval import RunReport, load_report
from monoexplore.eval.report import SUMMARY_METRICS, Better, atomic_write, median
from monoexplore.viz.map_figure import save_coverage_plot

FAILED = "failed"
NULL = "—"
#: Per-run values in the rows, the table and the aggregates (all report keys).
ROW_METRICS = ("coverage", "collisions", "min_clearance_m", "unscaled_flight_s", "flight_time_s")
ROW_KEYS = ("room", "strategy", "seed", "outcome", *ROW_METRICS[:4], "stop_reason",
            "flight_time_s", "error")  # fmt: skip


@dataclass(frozen=True)
class RunSpec:
    """One mission of the grid. ``room`` is passed to ``explore`` as given (a built-in name, a
    YAML path, ``gen:N``...); ``out`` is its run folder."""

    room: str
    strategy: str
    seed: int
    out: Path
    max_flight_time_s: float | None = None
    config_path: str | None = None  # --config FILE, loaded by the mission's own process

    def args(self) -> tuple[str, str, int, str, float | None, str | None]:
        return (self.room, self.strategy, self.seed, str(self.out), self.max_flight_time_s,
                self.config_path)


@dataclass(frozen=True)
class RunRow:
    """One run's line of the summary (``None`` = no value: a failed run, or not measured)."""

    room: str
    strategy: str
    seed: int
    outcome: str
    coverage: float | None = None
    collisions: int | None = None
    min_clearance_m: float | None = None
    unscaled_flight_s: float | None = None
    stop_reason: str | None = None
    flight_time_s: float | None = None
    error: str | None = None
    out_dir: str | None = None

    @property
    def failed(self) -> bool:
        return self.outcome == FAILED

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def row_from_report(spec: RunSpec, r: RunReport) -> RunRow:
    return RunRow(spec.room, spec.strategy, spec.seed, str(r.outcome), coverage=r.coverage,
                  collisions=r.collisions, min_clearance_m=r.min_clearance_m,
                  unscaled_flight_s=r.unscaled_flight_s, stop_reason=r.stop_reason,
                  flight_time_s=r.flight_time_s, out_dir=str(spec.out))  # fmt: skip


def failed_row(spec: RunSpec, error: BaseException) -> RunRow:
    return RunRow(spec.room, spec.strategy, spec.seed, FAILED, error=describe_error(error),
                  out_dir=str(spec.out))  # fmt: skip


class RunFailed(Exception):
    """A mission's exception as text: exceptions with their own ``__init__`` (``RoomError``,
    ``ReportError``...) do not survive the trip back from a worker process."""


def describe_error(exc: BaseException) -> str:
    if isinstance(exc, RunFailed):
        return str(exc)
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, BrokenProcessPool):
        return f"worker process died (killed or crashed) -- {text}"
    return text


# --- run folders -------------------------------------------------------------------------------
def room_label(room: str) -> str:
    """A folder-safe name for a room spec: ``gen:12`` -> ``gen-12``, a path -> its stem, a
    built-in name as it is. Nothing here assumes the spec is a file or a built-in room."""
    looks_like_path = "/" in room or os.sep in room or room.endswith((".yaml", ".yml"))
    name = Path(room).stem if looks_like_path else room
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.") or "room"


def room_labels(rooms: Iterable[str]) -> dict[str, str]:
    """:func:`room_label` per spec, made unique (``a/x.yaml`` and ``b/x.yaml``: ``x``, ``x-2``)."""
    out: dict[str, str] = {}
    for room in dict.fromkeys(rooms):
        base, label, k = room_label(room), room_label(room), 1
        while label in out.values():
            k += 1
            label = f"{base}-{k}"
        out[room] = label
    return out


def run_dir(out_dir: Path, room: str, strategy: str, seed: int, label: str | None = None) -> Path:
    return Path(out_dir) / (label or room_label(room)) / strategy / f"seed{seed}"


# --- running -----------------------------------------------------------------------------------
def _run_one(args: tuple[str, str, int, str, float | None, str | None]) -> str:
    room, strategy, seed, out, max_t, config_path = args
    os.environ.setdefault("MUJOCO_GL", "egl")
    from monoexplore.mission.config import load_mission_config
    from monoexplore.mission.runner import explore

    explore(room, seed, out, strategy=strategy, max_flight_time_s=max_t, progress=False,
            config=load_mission_config(config_path))
    return str(Path(out) / "report.json")


def _run_in_worker(args: tuple[str, str, int, str, float | None, str | None]) -> str:
    try:
        return _run_one(args)
    except Exception as exc:
        raise RunFailed(describe_error(exc)) from None


NOT_RUN = "not run: the grid was interrupted"


class Interrupt:
    """Ctrl-C / SIGTERM during a grid: no further mission starts, every running one is told
    to land (SIGINT: it lands and writes its report, outcome ``aborted``), and the summary
    of what ran is still written. One per grid."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self._pools: set[ProcessPoolExecutor] = set()
        self._lock = threading.Lock()

    def add(self, pool: ProcessPoolExecutor) -> None:
        with self._lock:
            self._pools.add(pool)

    def discard(self, pool: ProcessPoolExecutor) -> None:
        with self._lock:
            self._pools.discard(pool)

    def __call__(self, signum: int = signal.SIGINT, frame: object = None) -> None:
        self.event.set()
        with self._lock:
            procs = [p for pool in self._pools
                     for p in (getattr(pool, "_processes", None) or {}).values()]
        for proc in procs:  # (a terminal's Ctrl-C reached them already; SIGTERM did not)
            with contextlib.suppress(ProcessLookupError, OSError, ValueError):
                if proc.pid is not None:
                    os.kill(proc.pid, signal.SIGINT)


def _run_isolated(spec: RunSpec, interrupt: Interrupt | None = None) -> str:
    """One mission in a fresh process of its own (spawned: a fresh GL context; a worker that
    dies takes no other run with it; ``peak_rss_mb`` is this run's)."""
    if interrupt is not None and interrupt.event.is_set():
        raise RunFailed(NOT_RUN)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        fut = pool.submit(_run_in_worker, spec.args())
        if interrupt is not None:
            interrupt.add(pool)
        try:
            return fut.result()
        finally:
            if interrupt is not None:
                interrupt.discard(pool)


def _attempt(spec: RunSpec, run: Callable[[], str],
             interrupt: Interrupt | None = None) -> tuple[RunRow, RunReport | None]:
    if interrupt is not None and interrupt.event.is_set():
        return failed_row(spec, RunFailed(NOT_RUN)), None
    try:
        report = load_report(run())
    except (Exception, KeyboardInterrupt) as exc:  # one failed mission must not lose others
        if isinstance(exc, KeyboardInterrupt) and interrupt is not None:
            interrupt.event.set()  # a mission stopped on Ctrl-C: start no other
        written = spec.out / "report.json"
        if written.is_file():  # it landed and reported before stopping (outcome aborted);
            with contextlib.suppress(Exception):  # the row keeps the exception's text
                report = load_report(written)
                row = dataclasses.replace(row_from_report(spec, report),
                                          error=describe_error(exc))
                return row, report
        return failed_row(spec, exc), None
    return row_from_report(spec, report), report


def _progress(i: int, n: int, row: RunRow) -> None:
    what = row.error if row.failed else f"{row.outcome}, coverage {_cell(row.coverage, 3)}"
    sys.stderr.write(f"[{i}/{n}] {row.room} {row.strategy} seed {row.seed}: {what}\n")
    sys.stderr.flush()


def _pin_threads() -> None:
    """One mission per CPU: its BLAS, OpenMP and OpenCV thread pools to one thread each (a
    Ray worker otherwise sees every core of its node and oversubscribes it)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    with contextlib.suppress(Exception):
        import cv2

        cv2.setNumThreads(1)
    with contextlib.suppress(Exception):
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)


def _ray_mission(args: tuple[str, str, int, str, float | None, str | None]) -> tuple[str, str]:
    """A Ray task: one mission, threads pinned; returns the report's path and its text (on a
    cluster the run folder is the worker's: the text is what comes back)."""
    _pin_threads()
    path = _run_in_worker(args)
    return path, Path(path).read_text(encoding="utf-8")


def _run_on_ray(grid: list[RunSpec], address: str | None, jobs: int,
                finish: Callable[[tuple[RunRow, RunReport | None]], Any],
                interrupt: Interrupt | None) -> list[tuple[RunRow, RunReport | None]]:
    """Every run as a Ray task (1 CPU each): a local Ray with ``jobs`` CPUs when ``address``
    is empty, else the cluster at ``address``. A task that fails is a failed row with the
    task's error; Ctrl-C cancels the tasks (a running mission lands and reports)."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'ray>=2.40'") from None
    if address:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    else:
        ray.init(num_cpus=max(1, jobs), include_dashboard=False, ignore_reinit_error=True,
                 log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=0)(_ray_mission)
    results: dict[int, tuple[RunRow, RunReport | None]] = {}
    try:
        refs = {task.remote(g.args()): i for i, g in enumerate(grid)}
        pending = list(refs)
        while pending:
            if interrupt is not None and interrupt.event.is_set():
                for r in pending:
                    ray.cancel(r)
            ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in ready:
                i = refs[ref]
                results[i] = finish(_attempt(grid[i], lambda ref=ref, i=i: _ray_result(
                    ray, ref, grid[i]), interrupt))
    finally:
        ray.shutdown()
    return [results[i] for i in range(len(grid))]


def _ray_result(ray: Any, ref: Any, spec: RunSpec) -> str:
    try:
        _path, text = ray.get(ref)
    except ray.exceptions.TaskCancelledError:
        raise RunFailed(NOT_RUN) from None
    except ray.exceptions.RayTaskError as exc:
        cause = exc.cause if getattr(exc, "cause", None) is not None else exc
        raise RunFailed(describe_error(cause) if not isinstance(cause, RunFailed)
                        else str(cause)) from None
    local = spec.out / "report.json"
    if not local.is_file():  # a cluster's worker wrote it on its own disk
        local.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(local, text)
    return str(local)


def run_grid(grid: list[RunSpec], jobs: int, progress: bool = False,
             interrupt: Interrupt | None = None,
             ray_address: str | None = None) -> list[tuple[RunRow, RunReport | None]]:
    """Every run of ``grid``, in grid order: inline for ``jobs == 0`` (debugging, tests), else
    each in its own process, ``jobs`` at a time (at most one per core), or (``ray_address``
    not None: "" for a local Ray) each as a Ray task. After an ``interrupt`` the runs not
    started are rows that say so (``NOT_RUN``)."""
    done: list[tuple[RunRow, RunReport | None]] = []

    def finish(res: tuple[RunRow, RunReport | None]) -> tuple[RunRow, RunReport | None]:
        done.append(res)
        if progress:
            _progress(len(done), len(grid), res[0])
        return res

    if ray_address is not None:
        return _run_on_ray(grid, ray_address, max(1, jobs), finish, interrupt)
    if jobs == 0:
        return [finish(_attempt(g, lambda g=g: _run_one(g.args()), interrupt)) for g in grid]
    jobs = max(1, min(int(jobs), os.cpu_count() or 1, len(grid) or 1))
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(
            lambda g: finish(_attempt(g, lambda: _run_isolated(g, interrupt), interrupt)),
            grid))


# --- aggregates --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Aggregate:
    """One metric over a set of runs: median and worst of the values there are, how many runs
    have one (``n``) out of ``runs``, and how many of the others failed."""

    median: float | None
    worst: float | None
    n: int
    runs: int
    failed: int

    @property
    def missing(self) -> int:
        return self.runs - self.n


def aggregate(rows: list[RunRow], metric: str) -> Aggregate:
    values = [float(v) for r in rows if (v := getattr(r, metric)) is not None]
    failed = sum(r.failed for r in rows)
    if not values:
        return Aggregate(None, None, 0, len(rows), failed)
    worst = min(values) if SUMMARY_METRICS[metric] is Better.HIGHER else max(values)
    return Aggregate(median(values), worst, len(values), len(rows), failed)


def outcome_counts(rows: list[RunRow]) -> dict[str, int]:
    return dict(sorted(Counter(r.outcome for r in rows).items()))


def group_rows(rows: list[RunRow]) -> dict[tuple[str, str], list[RunRow]]:
    """Rows per (room spec, strategy), in first-seen order."""
    groups: dict[tuple[str, str], list[RunRow]] = {}
    for r in rows:
        groups.setdefault((r.room, r.strategy), []).append(r)
    return groups


def group_summary(room: str, strategy: str, rows: list[RunRow]) -> dict[str, Any]:
    return {"room": room, "strategy": strategy, "runs": len(rows),
            "failed": sum(r.failed for r in rows), "outcomes": outcome_counts(rows),
            "metrics": {m: _agg_dict(aggregate(rows, m)) for m in ROW_METRICS}}  # fmt: skip


def totals(rows: list[RunRow]) -> dict[str, Any]:
    """Over every run: collisions (sum; runs with at least one), coverage (median, min), worst
    minimum clearance, largest unscaled flight, outcome counts; each with its run count."""
    cov = aggregate(rows, "coverage")
    col = [r.collisions for r in rows if r.collisions is not None]
    clear = aggregate(rows, "min_clearance_m")
    unscaled = aggregate(rows, "unscaled_flight_s")
    return {
        "runs": len(rows), "failed": sum(r.failed for r in rows),
        "collisions": sum(col), "runs_with_collision": sum(c > 0 for c in col),
        "collisions_n": len(col),
        "coverage_median": cov.median, "coverage_min": cov.worst, "coverage_n": cov.n,
        "worst_min_clearance_m": clear.worst, "min_clearance_n": clear.n,
        "max_unscaled_flight_s": unscaled.worst, "unscaled_flight_n": unscaled.n,
        "outcomes": outcome_counts(rows),
    }  # fmt: skip


def summary(rows: list[RunRow]) -> dict[str, Any]:
    groups = [group_summary(room, s, g) for (room, s), g in group_rows(rows).items()]
    return {"groups": groups, "totals": totals(rows)}


def _agg_dict(a: Aggregate) -> dict[str, Any]:
    return {"median": a.median, "worst": a.worst, "n": a.n, "runs": a.runs,
            "failed": a.failed, "missing": a.missing}  # fmt: skip


# --- the table ---------------------------------------------------------------------------------
_DIGITS: dict[str, int | None] = {"coverage": 3, "collisions": None, "min_clearance_m": 2,
                                  "unscaled_flight_s": 1, "flight_time_s": 1}  # fmt: skip
_LABELS = {"coverage": "coverage", "collisions": "collisions",
           "min_clearance_m": "min clearance [m]", "unscaled_flight_s": "unscaled flight [s]",
           "flight_time_s": "flight time [s]"}  # fmt: skip


def _cell(v: float | int | str | None, digits: int | None = None) -> str:
    """A value for the table: ``—`` for null, numbers to ``digits`` decimals (``None``: as
    short as exact, e.g. a median of counts ``0.5``)."""
    if v is None:
        return NULL
    if isinstance(v, str):
        return v.replace("|", "\\|").replace("\n", " ")
    return f"{v:.{digits}f}" if digits is not None else f"{v:g}"


def _over(a: Aggregate) -> str:
    """``over 18/20 runs, 2 failed`` (and how many others had no value)."""
    text = f"over {a.n}/{a.runs} runs"
    if a.failed:
        text += f", {a.failed} failed"
    if a.missing - a.failed > 0:
        text += f", {a.missing - a.failed} without a value"
    return text


def _row_line(r: RunRow, max_error: int = 120) -> str:
    err = r.error if r.error is None or len(r.error) <= max_error else r.error[:max_error] + "…"
    cells = [r.room, r.strategy, str(r.seed), r.outcome,
             *(_cell(getattr(r, m), _DIGITS[m]) for m in ROW_METRICS[:4]),
             _cell(r.stop_reason), _cell(r.flight_time_s, 1),
             _cell(err) if err else ""]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def _group_line(room: str, strategy: str, rows: list[RunRow]) -> str:
    outcomes = ", ".join(f"{k} {v}" for k, v in outcome_counts(rows).items())
    parts = []
    for m in ROW_METRICS:
        a, d = aggregate(rows, m), _DIGITS[m]
        parts.append(f"median {_LABELS[m]} {_cell(a.median, d)} (worst {_cell(a.worst, d)}) "
                     f"{_over(a)}")  # fmt: skip
    return f"- **{room} · {strategy}**: {len(rows)} runs ({outcomes}); " + "; ".join(parts)


def totals_line(t: dict[str, Any]) -> str:
    n, failed = t["runs"], t["failed"]
    outcomes = ", ".join(f"{k} {v}" for k, v in t["outcomes"].items())
    cov = f"coverage median {_cell(t['coverage_median'], 3)}, min {_cell(t['coverage_min'], 3)}"
    return (f"**Totals**: {n} runs ({failed} failed); collisions in all runs {t['collisions']}, "
            f"runs with ≥1 collision {t['runs_with_collision']} (over {t['collisions_n']}/{n} "
            f"runs); {cov} (over {t['coverage_n']}/{n} runs); worst min clearance "
            f"{_cell(t['worst_min_clearance_m'], 2)} m (over {t['min_clearance_n']}/{n}); "
            f"max unscaled flight {_cell(t['max_unscaled_flight_s'], 1)} s (over "
            f"{t['unscaled_flight_n']}/{n}); outcomes: {outcomes}.")  # fmt: skip


def bench_markdown(rows: list[RunRow]) -> str:
    """Every run (failed ones too), then the aggregates per room x strategy, then the totals."""
    head = ["room", "strategy", "seed", "outcome", *(_LABELS[m] for m in ROW_METRICS[:4]),
            "stop reason", "flight time [s]", "error"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += [_row_line(r) for r in rows]
    lines += ["", "Per room × strategy (median and worst over the runs with a value; "
              f"worst = min where higher is better; {NULL} = no value):", ""]  # fmt: skip
    lines += [_group_line(room, s, g) for (room, s), g in group_rows(rows).items()]
    lines += ["", totals_line(totals(rows)), ""]
    return "\n".join(lines)


# --- the job -----------------------------------------------------------------------------------
def bench_explore(rooms: list[str], strategies: list[str], seeds: list[int],
                  json_path: str | Path | None, out_dir: str | Path, jobs: int = 2,
                  max_flight_time_s: float | None = None, progress: bool = True,
                  config_path: str | Path | None = None, ray_address: str | None = None) -> dict:
    """Run every (room, strategy, seed) mission (``jobs`` processes at a time, at most one per
    core; 0 = inline; ``ray_address``: as Ray tasks, "" for a local Ray); write
    ``summary.json``, ``summary.md`` and ``coverage_<room>.png`` in ``out_dir`` (and the JSON
    at ``json_path``); return the JSON: ``runs`` (one row per run, :data:`ROW_KEYS` plus
    ``out_dir``), ``failures`` (the failed rows), ``summary`` (per group, ``totals``) and
    ``table`` (Markdown)."""
    from monoexplore.mission.config import load_mission_config

    cfg_path = None if config_path is None else str(Path(config_path).resolve())
    load_mission_config(cfg_path)  # a bad file fails here, before any mission flies
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"grid folder {out}: cannot create it ({exc.strerror or exc})") from None
    labels = room_labels(rooms)
    grid = [RunSpec(r, s, n, run_dir(out, r, s, n, labels[r]), max_flight_time_s, cfg_path)
            for r in rooms for s in strategies for n in seeds]  # fmt: skip
    interrupt = Interrupt()
    with signals_to(interrupt):
        results = run_grid(grid, jobs, progress, interrupt, ray_address)
    rows = [row for row, _ in results]
    _coverage_plots(out, labels, [(g, rep) for g, (_, rep) in zip(grid, results, strict=True)])
    result = {"rooms": rooms, "strategies": strategies, "seeds": seeds,
              "max_flight_time_s": max_flight_time_s, "runs": [r.to_dict() for r in rows],
              "failures": [r.to_dict() for r in rows if r.failed], "summary": summary(rows),
              "table": bench_markdown(rows)}  # fmt: skip
    text = json.dumps(result, indent=2, allow_nan=False)
    atomic_write(out / "summary.json", text)
    atomic_write(out / "summary.md", result["table"])
    if json_path is not None:
        atomic_write(json_path, text)
    if interrupt.event.is_set():  # the summary of what ran is written: now stop
        raise GridInterrupted(result)
    return result


class GridInterrupted(KeyboardInterrupt):
    """The grid stopped on Ctrl-C / SIGTERM; ``result`` is what was written (the runs that
    had not started are rows ``NOT_RUN``)."""

    def __init__(self, result: dict) -> None:
        super().__init__("the grid was interrupted")
        self.result = result


@contextlib.contextmanager
def signals_to(handler: Callable[[int, object], None]) -> Iterator[None]:
    """SIGINT and SIGTERM call ``handler`` while the grid runs (main thread only)."""
    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: the caller handles signals
        pass
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _coverage_plots(out: Path, labels: dict[str, str],
                    runs: list[tuple[RunSpec, RunReport | None]]) -> None:
    for room, label in labels.items():
        curves = {f"{g.strategy}/{g.seed}": rep.coverage_curve for g, rep in runs
                  if rep is not None and g.room == room}  # fmt: skip
        if curves:
            save_coverage_plot(curves, out / f"coverage_{label}.png",
                               f"Coverage over time: {room}")  # fmt: skip
