"""``monoexplore bench loop``: where the CPU of the whole loop goes (issue 13).

One fixed scripted flight through the real mission loop -- the same ``explore()`` that the
main job runs (autoInit, SLAM, fusion, control, exploration manager, recording), with the
thesis's static ``star`` path instead of the dynamic planner so that every run flies the
same moves -- and the report's ``stage_cpu_ms_per_s`` printed as a table: CPU milliseconds
per simulated second for each stage (:mod:`monoexplore.bus.profile`), with the realtime
factors and the tracker's and planner's medians beside it.
"""

from __future__ import annotations

import json
import platform
import tempfile
import time
from pathlib import Path

from monoexplore.eval.report import atomic_write
from monoexplore.mission.config import MissionConfig


def stage_table(stages: dict[str, float]) -> str:
    """The stage table: ms per simulated second and share of the total, largest first."""
    total = stages.get("total", 0.0) or sum(v for k, v in stages.items() if k != "total")
    rows = sorted(((k, v) for k, v in stages.items() if k != "total"), key=lambda kv: -kv[1])
    lines = ["| stage | CPU ms per s | share |", "|---|---|---|"]
    for k, v in rows:
        share = 100.0 * v / total if total > 0 else 0.0
        lines.append(f"| {k} | {v:.1f} | {share:.0f} % |")
    lines.append(f"| **total** | **{total:.1f}** | 100 % |")
    return "\n".join(lines)


def bench_loop(room: str, seconds: float, json_path: str | Path | None = None, seed: int = 1,
               out: str | Path | None = None, config: MissionConfig | None = None,
               strategy: str = "star", progress: bool = True,
               started_s: float | None = None) -> dict:
    """Fly ``seconds`` of the scripted mission in ``room``; the result dict (also written to
    ``json_path``). ``out`` keeps the run folder (default: a temporary one, removed)."""
    from monoexplore.mission.runner import explore

    t0 = time.perf_counter() if started_s is None else started_s
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        run_dir = Path(out) if out is not None else Path(tmp) / "run"
        report = explore(room, seed, run_dir, strategy=strategy, max_flight_time_s=seconds,
                         progress=progress, config=config, started_s=t0)
    stages = dict(report.stage_cpu_ms_per_s or {})
    result = {
        "room": report.room, "seed": seed, "strategy": strategy, "seconds": seconds,
        "flight_time_s": report.flight_time_s, "wall_time_s": report.wall_time_s,
        "realtime_factor": report.realtime_factor,
        "flight_realtime_factor": report.flight_realtime_factor,
        "slam_track_ms_p50": report.slam_track_ms_p50,
        "planner_ms_p50": report.planner_ms_p50, "peak_rss_mb": report.peak_rss_mb,
        "outcome": str(report.outcome), "collisions": report.collisions,
        "stage_cpu_ms_per_s": stages,
        "cores_busy": round(stages.get("total", 0.0) / 1000.0, 3),
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or
                    platform.machine()},
        "table": stage_table(stages) if stages else None,
    }
    if json_path is not None:
        atomic_write(Path(json_path), json.dumps(result, indent=2) + "\n")
    return result
