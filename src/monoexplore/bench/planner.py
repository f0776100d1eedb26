"""``monoexplore bench planner``: time one planning decision on grids of growing size.

One decision = grid update (cloud filter, point density, ray casting, visited square) +
distance transforms + target and orientation, on a realistic synthetic cloud: features on
the walls of a room and on box obstacles inside it, some on the floor and ceiling (removed by
the pass-through), isolated outliers (removed by the radius filter), and a small per-update
jitter standing in for bundle adjustment (so the grid, and the distance maps, change every
time). The drone follows its own decisions so the map grows as in a flight.
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from monoexplore.errors import ConfigError
from monoexplore.explore import DronePose, ExploreConfig, Planner
from monoexplore.explore.distance import (
    DRA_MAX_RELATIVE_ERROR,
    dra_reference,
    edt_fast,
    edt_reference,
)


def _surface_points(rng: np.random.Generator, n: int, segments: np.ndarray, z_top: np.ndarray):
    """``n`` points on vertical segments (k, 2, 2), chosen by length, up to height ``z_top``."""
    seg_len = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    pick = rng.choice(len(segments), size=n, p=seg_len / seg_len.sum())
    t = rng.random(n)[:, None]
    xy = segments[pick, 0] + t * (segments[pick, 1] - segments[pick, 0])
    z = rng.random(n) * z_top[pick]
    return np.column_stack([xy + rng.normal(0.0, 0.02, (n, 2)), z])


def _box_segments(cx: float, cy: float, sx: float, sy: float) -> np.ndarray:
    c = np.array([[cx - sx, cy - sy], [cx + sx, cy - sy], [cx + sx, cy + sy], [cx - sx, cy + sy]])
    return np.stack([c, np.roll(c, -1, axis=0)], axis=1)


def synthetic_room_cloud(half_size_m: float, n_points: int, seed: int = 0) -> np.ndarray:
    """A realistic PTAM-like map of a square room (map frame, take-off at the origin)."""
    rng = np.random.default_rng(seed)
    h = half_size_m
    walls = _box_segments(0.3 * h, 0.1 * h, h, 0.8 * h)
    boxes = [_box_segments(0.6 * h, 0.45 * h, 0.12 * h, 0.08 * h),
             _box_segments(-0.35 * h, -0.4 * h, 0.1 * h, 0.1 * h)]
    segs = np.concatenate([walls, *boxes])
    z_top = np.concatenate([np.full(len(walls), 2.7), np.full(len(segs) - len(walls), 0.9)])
    n_floor, n_out = n_points // 10, n_points // 50
    surf = _surface_points(rng, n_points - n_floor - n_out, segs, z_top)
    floor = np.column_stack([rng.uniform(-h, h, (n_floor, 2)), rng.uniform(-0.05, 0.15, n_floor)])
    out = np.column_stack([rng.uniform(-h, h, (n_out, 2)), rng.uniform(0.2, 2.7, n_out)])
    return np.concatenate([surf, floor, out])


def _config(size: int, resolution_m: float, base: ExploreConfig | None = None) -> ExploreConfig:
    """``base`` (the mission tree's ``explore`` part; default the defaults) on a ``size`` x
    ``size`` grid centred on the origin."""
    half = size * resolution_m / 2.0
    base = base or ExploreConfig()
    grid = replace(base.grid, resolution_m=resolution_m, width_cells=size, height_cells=size,
                   origin_xy_m=(-half, -half))
    return replace(base, grid=grid)


def bench_one_size(size: int, points: int, repeats: int, seed: int = 0,
                   resolution_m: float = 0.1, explore: ExploreConfig | None = None) -> dict:
    """Time ``repeats`` decisions (update + plan) on a ``size`` x ``size`` grid."""
    planner = Planner(_config(size, resolution_m, explore))
    cloud = synthetic_room_cloud(0.4 * size * resolution_m, points, seed)
    rng = np.random.default_rng(seed + 1)
    pose = DronePose(0.0, 0.0, 1.0, 0.0)
    planner.update(cloud, pose)
    planner.plan(pose)  # warm-up (ray tables, caches)
    totals, cpu, updates, kinds = [], [], [], {}
    for _ in range(repeats):
        jittered = cloud + rng.normal(0.0, 0.005, cloud.shape)
        c0, t0 = time.process_time(), time.perf_counter()
        planner.update(jittered, pose)
        t1 = time.perf_counter()
        d = planner.plan(pose)
        totals.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        updates.append((t1 - t0) * 1e3)
        kinds[d.kind.value] = kinds.get(d.kind.value, 0) + 1
        if d.is_action:
            pose = DronePose(d.x, d.y, pose.z, math.radians(d.yaw_deg))
    ms = np.array(totals)
    return {
        "size": size, "cells": size * size, "points": points, "repeats": repeats,
        # one whole decision: a new cloud into the grids (update) and the choice (plan)
        "decision_ms_p50": float(np.percentile(ms, 50)),
        "decision_ms_p90": float(np.percentile(ms, 90)),
        "decision_ms_max": float(ms.max()),
        "decision_cpu_ms_p50": float(np.percentile(cpu, 50)),  # this process's CPU time
        "update_ms_p50": float(np.percentile(updates, 50)),  # filter + grid + visited
        # plan() alone (distance transforms + choice): what report.json's planner_ms_p50 is
        "planner_ms_p50": float(np.percentile(planner.decision_ms[1:], 50)),
        "decision_kinds": kinds,
        "distance_recomputations": planner.distances.recomputations,
    }


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def bench_distance_transforms(size: int, points: int = 5000, seed: int = 0,
                              resolution_m: float = 0.1,
                              explore: ExploreConfig | None = None) -> dict:
    """DRA (Algorithm 4, pure Python) against the exact EDTs on the benchmark room's obstacles:
    timings and DRA's error (cells)."""
    planner = Planner(_config(size, resolution_m, explore))
    planner.update(synthetic_room_cloud(0.4 * size * resolution_m, points, seed))
    feats = planner.occupancy.obstacle
    exact, dra = edt_reference(feats), dra_reference(feats)
    err = dra - exact
    rel = err[exact > 0] / exact[exact > 0]
    return {
        "size": size, "obstacle_cells": int(feats.sum()),
        "dra_ms": _median_ms(lambda: dra_reference(feats), 3),
        "scipy_edt_ms": _median_ms(lambda: edt_reference(feats), 20),
        "opencv_edt_ms": _median_ms(lambda: edt_fast(feats), 20),
        "dra_max_error_cells": float(err.max()),
        "dra_max_relative_error": float(rel.max()) if rel.size else 0.0,
        "dra_inexact_cells": int((err > 1e-9).sum()),
        "dra_relative_error_bound": DRA_MAX_RELATIVE_ERROR,
        "opencv_vs_scipy_max_diff_cells": float(np.abs(edt_fast(feats) - exact).max()),
    }


def bench_planner(
    json_path: str | None = None,
    sizes: tuple[int, ...] = (100, 200, 300, 400),
    points: int = 5000,
    repeats: int = 30,
    seed: int = 0,
    dra_sizes: tuple[int, ...] = (100, 200),
    explore: ExploreConfig | None = None,
) -> dict:
    """Run the planner benchmark; write JSON to ``json_path`` if given; return the result.

    ``decision_ms_p50`` per size is the median of one full decision (grid update + distance
    transforms + target and orientation; acceptance: <= 10 ms at 200 x 200 with 5,000 points);
    ``planner_ms_p50`` is ``plan()`` alone, the same quantity as report.json's.
    ``dra_sizes`` also compares DRA with the exact transforms (DRA is slow: keep them small).
    """
    if points < 1 or repeats < 1 or not sizes or min((*sizes, *dra_sizes)) < 3:
        raise ConfigError("bench_planner: need points >= 1, repeats >= 1 and sizes >= 3")
    results = [bench_one_size(s, points, repeats, seed, explore=explore) for s in sizes]
    out = {
        "benchmark": "planner",
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "sizes": results,
        "decision_ms_p50": {str(r["size"]): r["decision_ms_p50"] for r in results},
        "planner_ms_p50": {str(r["size"]): r["planner_ms_p50"] for r in results},
        "distance_transforms": [bench_distance_transforms(s, points, seed, explore=explore)
                                for s in dra_sizes],
    }
    if json_path is not None:
        Path(json_path).write_text(json.dumps(out, indent=2))
    return out
