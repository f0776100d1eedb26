"""``monoexplore bench explore``: the grid of missions rooms x strategies x seeds, in parallel
processes (at most one per core), with per-run reports, a summary table (median and worst of
each metric per room x strategy) and coverage-curve plots per room."""

from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from monoexplore.eval import RunReport, load_report, summarize, summary_markdown, write_summary
from monoexplore.eval.report import atomic_write, summary_to_dict
from monoexplore.viz.map_figure import save_coverage_plot


def _run_one(args: tuple[str, str, int, str, float | None]) -> str:
    room, strategy, seed, out, max_t = args
    os.environ.setdefault("MUJOCO_GL", "egl")
    from monoexplore.mission.runner import explore

    explore(room, seed, out, strategy=strategy, max_flight_time_s=max_t, progress=False)
    return str(Path(out) / "report.json")


def run_dir(out_dir: Path, room: str, strategy: str, seed: int) -> Path:
    return out_dir / Path(room).stem / strategy / f"seed{seed}"


def bench_explore(rooms: list[str], strategies: list[str], seeds: list[int],
                  json_path: str | Path | None, out_dir: str | Path, jobs: int = 2,
                  max_flight_time_s: float | None = None) -> dict:
    """Run every (room, strategy, seed) mission in ``jobs`` processes (at most one per core;
    0 = inline); returns (and writes) the per-run reports, the summary and its table."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    grid = [(r, s, n, str(run_dir(out, r, s, n)), max_flight_time_s)
            for r in rooms for s in strategies for n in seeds]
    failures: list[dict] = []
    reports: list[RunReport] = []

    def collect(g: tuple, result: object) -> None:
        try:
            reports.append(load_report(result() if callable(result) else result))
        except Exception as exc:  # one failed mission must not lose the others
            failures.append({"room": g[0], "strategy": g[1], "seed": g[2],
                             "error": f"{type(exc).__name__}: {exc}"})

    if jobs == 0:  # inline, in this process (debugging, tests)
        for g in grid:
            collect(g, lambda g=g: _run_one(g))
    else:
        jobs = max(1, min(int(jobs), os.cpu_count() or 1, len(grid)))
        ctx = multiprocessing.get_context("spawn")  # a fresh GL context per process
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futures = {pool.submit(_run_one, g): g for g in grid}
            for fut, g in futures.items():
                collect(g, fut.result)
    groups = summarize(reports)
    write_summary(groups, out)
    for room in rooms:
        name = Path(room).stem
        curves = {f"{r.strategy}/{r.seed}": r.coverage_curve for r in reports
                  if r.room == name or Path(room).stem == r.room}
        if curves:
            save_coverage_plot(curves, out / f"coverage_{name}.png", f"Coverage over time: {name}")
    result = {"runs": [r.to_dict() for r in reports], "failures": failures,
              "summary": summary_to_dict(groups), "table": summary_markdown(groups)}
    if json_path is not None:
        atomic_write(json_path, json.dumps(result, indent=2))
    return result
