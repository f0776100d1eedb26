"""``monoexplore bench faults`` (issue 14): one mission per (fault, room, seed), each with one
scheduled fault (``drone/faults.py``) injected at ``--at`` seconds of flight, and a row per run
saying how it ended: ``fault, room, seed, outcome, collisions, min_clearance_m, coverage,
report_written, recording_ok`` (the MCAP read back end to end by ``rosbags``, a reader we did
not write) and ``unhandled_exception`` (its text, or null).

The missions run through ``bench explore``'s grid runner (a process each, ``--jobs`` at a
time; a mission that fails is a row, not a lost grid); each gets a config file of its own
(``OUT/configs/FAULT.yaml``: the base ``--config`` plus ``faults.inject``).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from monoexplore.bench.explore import Interrupt, RunSpec, room_labels, run_grid, signals_to
from monoexplore.config import to_mapping
from monoexplore.drone.faults import FaultKind, FaultSpec
from monoexplore.errors import ConfigError
from monoexplore.eval.report import atomic_write

_K = FaultKind

#: the catalogue ``--faults all`` runs: (kind, duration s, strength), named for the table
CATALOGUE: dict[str, tuple[FaultKind, float, float]] = {
    "camera_blackout_2s": (_K.CAMERA_BLACKOUT, 2.0, 0.0),
    "frame_drop_10": (_K.FRAME_DROP, 30.0, 0.1),
    "frame_drop_30": (_K.FRAME_DROP, 30.0, 0.3),
    "frame_jitter": (_K.FRAME_JITTER, 30.0, 0.1),
    "video_stall_300ms": (_K.VIDEO_STALL, 0.3, 0.0),
    "exposure_jump": (_K.EXPOSURE_JUMP, 20.0, 1.8),
    "lighting_ramp": (_K.LIGHTING_RAMP, 30.0, 0.5),
    "motion_blur": (_K.MOTION_BLUR, 10.0, 7.0),
    "garbage_black": (_K.GARBAGE_FRAME, 0.1, 0.0),
    "garbage_noise": (_K.GARBAGE_FRAME, 0.1, 1.0),
    "garbage_size": (_K.GARBAGE_FRAME, 0.1, 2.0),
    "navdata_nan": (_K.NAVDATA_NAN, 10.0, 0.2),
    "navdata_spikes": (_K.NAVDATA_SPIKE, 10.0, 2.0),
    "navdata_dropout_1s": (_K.NAVDATA_DROPOUT, 1.0, 0.0),
    "altimeter_dropout": (_K.ALTIMETER_DROPOUT, 3.0, 0.0),
    "altimeter_spikes": (_K.ALTIMETER_SPIKE, 10.0, 1.0),
    "altimeter_desk": (_K.ALTIMETER_OFFSET, 5.0, 0.75),
    "battery_sag": (_K.BATTERY_SAG, 60.0, 15.0),
    "command_loss_1s": (_K.COMMAND_LOSS, 1.0, 0.0),
    # 0.5 N on the 0.42 kg AR.Drone for 1.5 s (1.2 m/s^2: 58 % of what its 12 deg tilt can
    # answer, 2.1 m/s^2 -- a stronger gust pushes any such drone); a 0.13 N draught
    "wind_gust": (_K.WIND_GUST, 1.5, 1.2),
    "wind_drift": (_K.WIND_DRIFT, 60.0, 0.3),
    "kill_render_worker": (_K.KILL_RENDER_WORKER, 0.1, 0.0),
    "kill_ba_worker": (_K.KILL_BA_WORKER, 0.1, 0.0),
}

ROW_KEYS = ("fault", "room", "seed", "outcome", "collisions", "min_clearance_m", "coverage",
            "report_written", "recording_ok", "unhandled_exception")


def fault_names(spec: str) -> list[str]:
    """``all`` or a comma list of catalogue names; unknown names are refused by name."""
    if spec.strip() == "all":
        return list(CATALOGUE)
    names = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [n for n in names if n not in CATALOGUE]
    if not names or unknown:
        raise ConfigError(f"--faults: unknown fault(s) {', '.join(unknown) or '(none)'}; "
                          f"known: all, {', '.join(CATALOGUE)}")
    return names


def fault_spec(name: str, at_s: float) -> FaultSpec:
    kind, duration, strength = CATALOGUE[name]
    return FaultSpec(kind, at_s, duration, strength)


def recording_ok(path: Path) -> bool:
    """The MCAP opens in ``rosbags`` and every message of every connection deserialises."""
    try:
        from rosbags.highlevel import AnyReader

        with AnyReader([path]) as reader:
            for conn, _t, raw in reader.messages():
                reader.deserialize(raw, conn.msgtype)
        return True
    except Exception:  # any failure to read it back is the answer
        return False


@dataclass(frozen=True)
class FaultRow:
    fault: str
    room: str
    seed: int
    outcome: str
    collisions: int | None
    min_clearance_m: float | None
    coverage: float | None
    report_written: bool
    recording_ok: bool
    unhandled_exception: str | None

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ROW_KEYS}


def bench_faults(rooms: list[str], faults: list[str], seeds: list[int],
                 json_path: str | Path | None, out_dir: str | Path, jobs: int = 2,
                 max_flight_time_s: float | None = 120.0, at_s: float = 40.0,
                 progress: bool = True, config_path: str | Path | None = None) -> dict:
    """Every (fault, room, seed) mission; ``summary.json`` / ``summary.md`` in ``out_dir``
    (and the JSON at ``json_path``)."""
    from monoexplore.mission.config import load_mission_config

    base = load_mission_config(None if config_path is None else str(config_path))
    out = Path(out_dir)
    try:
        (out / "configs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"grid folder {out}: cannot create it ({exc.strerror or exc})") from None
    labels = room_labels(rooms)
    grid: list[tuple[str, RunSpec]] = []
    for name in faults:
        tree = to_mapping(base)
        tree["faults"]["inject"] = [to_mapping(fault_spec(name, at_s))]
        cfg_file = out / "configs" / f"{name}.yaml"
        atomic_write(cfg_file, yaml.safe_dump(tree, sort_keys=False))
        load_mission_config(str(cfg_file))  # a bad tree fails here, before any flight
        for r in rooms:
            for n in seeds:
                run = out / name / labels[r] / f"seed{n}"
                grid.append((name, RunSpec(r, "dynamic", n, run, max_flight_time_s,
                                           str(cfg_file.resolve()))))
    interrupt = Interrupt()
    with signals_to(interrupt):
        results = run_grid([g for _, g in grid], jobs, progress, interrupt)
    rows = []
    for (name, spec), (row, report) in zip(grid, results, strict=True):
        mcap = spec.out / "run.mcap"
        rows.append(FaultRow(
            name, spec.room, spec.seed, row.outcome,
            None if report is None else report.collisions,
            None if report is None else report.min_clearance_m,
            None if report is None else report.coverage,
            (spec.out / "report.json").is_file(),
            mcap.is_file() and recording_ok(mcap), row.error))
    result = {"rooms": rooms, "faults": faults, "seeds": seeds, "at_s": at_s,
              "max_flight_time_s": max_flight_time_s, "runs": [r.to_dict() for r in rows],
              "table": faults_markdown(rows)}
    text = json.dumps(result, indent=2, allow_nan=False)
    atomic_write(out / "summary.json", text)
    atomic_write(out / "summary.md", result["table"])
    if json_path is not None:
        atomic_write(json_path, text)
    return result


def faults_markdown(rows: list[FaultRow]) -> str:
    """One line per fault: runs, outcomes, collisions, worst clearance, reports and
    recordings written, unhandled exceptions (missing values shown, not dropped)."""
    head = ("| fault | runs | outcomes | collisions | min clearance | reports | recordings "
            "| exceptions |\n|---|---|---|---|---|---|---|---|\n")
    lines = []
    for name in dict.fromkeys(r.fault for r in rows):
        rs = [r for r in rows if r.fault == name]
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(Counter(r.outcome for r in rs).items()))
        cols = [r.collisions for r in rs]
        coll = "–" if all(c is None for c in cols) else str(sum(c or 0 for c in cols)) + (
            f" ({sum(c is None for c in cols)} missing)" if None in cols else "")
        clear = [r.min_clearance_m for r in rs if r.min_clearance_m is not None]
        lines.append(f"| {name} | {len(rs)} | {outcomes} | {coll} | "
                     f"{f'{min(clear):.2f} m' if clear else '–'} | "
                     f"{sum(r.report_written for r in rs)}/{len(rs)} | "
                     f"{sum(r.recording_ok for r in rs)}/{len(rs)} | "
                     f"{sum(r.unhandled_exception is not None for r in rs)} |")
    return head + "\n".join(lines) + "\n"
