"""The ``monoexplore`` command line: a thin parser over library functions.

Every command is a function in the library (``sim.record.record_dataset``,
``bench.render.bench_render``...); this module only parses arguments, imports lazily (so
``--help`` is instant and a missing optional piece fails only its own command), and has one
error boundary that turns known errors into one clean line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


_STARTED_S = time.perf_counter()  # the command's start: realtime_factor counts from it

def _print_json(result: dict) -> None:
    print(json.dumps(result, indent=2, sort_keys=False))


# --- commands ----------------------------------------------------------------------------------


def _out_dir(path: str | None, force: bool, flag: str = "--out") -> None:
    """Refuse an ``--out`` that cannot be a fresh output folder, before anything runs (and
    without creating anything): a file, a folder that already holds files (unless
    ``--force``), or a place where no folder can be written."""
    import os
    from pathlib import Path

    from monoexplore.errors import ConfigError

    if path is None:
        return
    p = Path(path).absolute()
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{flag} {path}: is a file, not a folder")
    if p.is_dir():
        if any(p.iterdir()) and not force:
            raise ConfigError(f"{flag} {path}: already holds files (an earlier run?); choose "
                              "a new folder, or --force to write over it")
        where = p
    else:
        where = next(a for a in p.parents if a.exists())
        if not where.is_dir():
            raise ConfigError(f"{flag} {path}: {where} is a file, not a folder")
    if not os.access(where, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: cannot write in {where}")

def cmd_rooms(args: argparse.Namespace) -> int:
    from monoexplore.world import builtin_rooms, load_room

    for name in builtin_rooms():
        room = load_room(name)
        x0, y0, x1, y1 = room.bounds()
        print(
            f"{name:10s} {x1 - x0:4.1f} x {y1 - y0:4.1f} m, ceiling {room.ceiling:.1f} m, "
            f"{len(room.outline)} walls, {len(room.obstacles)} obstacles"
        )
    return 0


def cmd_rooms_generate(args: argparse.Namespace) -> int:
    from monoexplore.world.generator import write_generated_room

    gen = write_generated_room(args.seed, args.out, overwrite=args.force)
    print(f"wrote {args.out}: {gen.summary()}")
    return 0


def cmd_check_room(args: argparse.Namespace) -> int:
    from monoexplore.world import load_room

    room = load_room(args.room)
    print(f"{args.room}: ok (room '{room.name}', {len(room.obstacles)} obstacles)")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from monoexplore.bench.render import render_view

    x, y, z, yaw = args.pose
    render_view(args.room, x, y, z, yaw, args.out)
    print(f"wrote {args.out}")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    from monoexplore.backends import parse_drone_spec
    from monoexplore.errors import ConfigError
    from monoexplore.sim.record import record_dataset

    options = _backend_options(args)  # a hardware drone's --ports / --camera, checked first
    name, _ = parse_drone_spec(args.drone)
    if name != "sim":
        if args.room is not None or args.trajectory is not None:
            raise ConfigError(f"record --drone {args.drone}: --room and --trajectory are the "
                              "simulator's (a hardware drone is carried by hand, not flown)")
        from monoexplore.backends.record import record_drone

        _out_dir(args.out, args.force)
        _print_json(record_drone(args.drone, args.seconds, args.out, **options))
        return 0
    if args.room is None or args.trajectory is None:
        raise ConfigError("record --drone sim needs --room and --trajectory")
    _out_dir(args.out, args.force)
    result = record_dataset(
        args.room, args.trajectory, args.seconds, args.out, seed=args.seed, progress=True
    )
    _print_json(result)
    return 0


def cmd_bench_render(args: argparse.Namespace) -> int:
    from monoexplore.bench.render import bench_render

    _print_json(bench_render(args.room, args.frames, args.json, seed=args.seed))
    return 0


def cmd_bench_planner(args: argparse.Namespace) -> int:
    from monoexplore.bench.planner import bench_planner
    from monoexplore.mission.config import load_mission_config

    explore = load_mission_config(args.config).explore  # the mission tree's explore part
    _print_json(bench_planner(args.json, explore=explore))
    return 0


def cmd_bench_slam(args: argparse.Namespace) -> int:
    from monoexplore.bench.slam import bench_slam
    from monoexplore.mission.config import load_mission_config

    slam = load_mission_config(args.config).slam  # the mission tree's slam part
    result = bench_slam(
        args.room,
        args.trajectory,
        args.json,
        keyframe_policy=args.keyframe_policy,
        dataset_dir=args.dataset,
        inline_mapper=args.inline_mapper,
        config=slam,
    )
    _print_json(result)
    return 0


def cmd_bench_control(args: argparse.Namespace) -> int:
    from monoexplore.bench.control import bench_control
    from monoexplore.mission.config import load_mission_config

    cfg = load_mission_config(args.config)  # a bad file: one line, nothing flown
    _print_json(bench_control(args.room, args.seed, args.tum_defaults, args.json, cfg,
                              progress=True))
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from monoexplore.bench.identify import identify_dataset

    _print_json(identify_dataset(args.dataset, args.json))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from monoexplore.sim.record import survey_demo

    _print_json(survey_demo(args.room, args.out, seed=args.seed))
    return 0


def cmd_explore(args: argparse.Namespace) -> int:
    import dataclasses

    from monoexplore.backends import parse_drone_spec
    from monoexplore.mission.config import load_mission_config
    from monoexplore.mission.runner import explore

    cfg = load_mission_config(args.config)  # before take-off: a bad file flies nothing
    name, _ = parse_drone_spec(args.drone)  # an unknown backend: one line, nothing started
    room = args.room or ("airlab" if name == "sim" else None)
    # a flag overrides the file only when given: `--config RUN/config.yaml` re-runs a run
    strategy = args.strategy or cfg.explore.strategy.value
    out = args.out or f"runs/{room or name}-{strategy}-{args.seed}"
    options = _backend_options(args)
    _out_dir(out, args.force)
    if args.blackout_at is not None:  # added to the file's faults, not instead of them
        cfg = dataclasses.replace(cfg, faults=dataclasses.replace(
            cfg.faults, blackout_start_s=args.blackout_at, blackout_duration_s=args.blackout_s))
    report = explore(room, args.seed, out, strategy=strategy,
                     max_flight_time_s=args.max_flight_time, progress=not args.quiet,
                     config=cfg, drone=args.drone, started_s=_STARTED_S,
                     backend_options=options)
    d = report.to_dict()
    d.pop("coverage_curve")
    _print_json(d | {"out": out})
    return 0


def cmd_score(args: argparse.Namespace) -> int:
    from monoexplore.mission.score import score_run
    from monoexplore.world import load_room

    report = score_run(args.run, load_room(args.room), args.truth, args.out)
    d = report.to_dict()
    d.pop("coverage_curve")
    _print_json(d | {"out": str(args.out or f"{args.run}/scored")})
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    from monoexplore.errors import CalibrationError
    from monoexplore.geometry.calibrate import calibrate, images_in, parse_board, video_frames

    board = parse_board(args.board)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise CalibrationError(f"--out {out} exists (--force writes over it)")
    if not out.parent.is_dir():
        raise CalibrationError(f"--out {out}: no folder {out.parent}")
    views = images_in(args.images) if args.images else video_frames(args.video, args.every)
    result = calibrate(views, board, args.square, min_views=args.min_views)
    result.camera.save_yaml(out)
    c = result.camera
    _print_json({"out": str(out), "width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy,
                 "cx": c.cx, "cy": c.cy, "distortion": [float(v) for v in c.dist],
                 "horizontal_fov_deg": round(math.degrees(c.horizontal_fov_rad()), 2),
                 "rms_px": round(result.rms_px, 4), "views_used": result.views_used,
                 "views_skipped": result.views_skipped})
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    from monoexplore.mission.config import load_mission_config, mission_config_yaml

    sys.stdout.write(mission_config_yaml(load_mission_config(args.config)))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from monoexplore.mission.replay import replay_run

    result = replay_run(args.recording)
    _print_json(result)
    return 0 if result["same_decisions"] else 1


def cmd_station(args: argparse.Namespace) -> int:
    from monoexplore.mission.config import load_mission_config
    from monoexplore.station import run_station

    mission = load_mission_config(args.config)  # before anything is started
    options = _backend_options(args)  # a hardware drone's --ports / --camera, checked first
    return run_station(args.room, args.seed, args.host, args.port, args.out, args.replay,
                       mission_config=mission, drone=args.drone, backend_options=options)


def _seeds(text: str) -> list[int]:
    """``5`` -> seeds 1..5; ``1,3,7`` -> those seeds (each >= 0; at least one)."""
    try:
        if "," in text:
            seeds = [int(v) for v in text.split(",") if v.strip()]
        else:
            seeds = list(range(1, int(text) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds: expected N or a list like 1,2,3, got "
                                         f"{text!r}") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"--seeds: expected N >= 1 or a list of seeds >= 0, "
                                         f"got {text!r}")
    return seeds


def _flight_seconds(text: str) -> float:
    """A positive duration of at most an hour (a recording keeps every frame)."""
    v = _positive_float(text)
    if v > 3600.0:
        raise argparse.ArgumentTypeError(f"expected at most 3600 s, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _positive_int(text: str) -> int:
    if not text.isascii() or not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return int(text)


def _nonnegative_int(text: str) -> int:
    if not text.isascii() or not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return int(text)


def cmd_bench_loop(args: argparse.Namespace) -> int:
    from monoexplore.bench.loop import bench_loop
    from monoexplore.mission.config import load_mission_config

    cfg = load_mission_config(args.config)  # before take-off: a bad file flies nothing
    if args.out is not None:
        _out_dir(args.out, args.force)
    result = bench_loop(args.room, args.seconds, args.json, seed=args.seed, out=args.out,
                        config=cfg, progress=not args.quiet, started_s=_STARTED_S)
    table = result.pop("table")
    _print_json(result)
    if table:
        print(table)
    return 0


def cmd_bench_explore(args: argparse.Namespace) -> int:
    from monoexplore.bench.explore import GridInterrupted, bench_explore
    from monoexplore.errors import ConfigError
    from monoexplore.explore.config import StrategyKind
    from monoexplore.world import expand_room_specs

    rooms = expand_room_specs(args.rooms.split(","))
    known = [k.value for k in StrategyKind]
    bad = [st for st in args.strategies.split(",") if st not in known]
    if bad:
        raise ConfigError(f"--strategies: unknown {', '.join(map(repr, bad))} "
                          f"(known: {', '.join(known)})")
    _out_dir(args.out, args.force)
    try:
        result = bench_explore(rooms, args.strategies.split(","), args.seeds,
                               args.json, args.out, jobs=args.jobs,
                               max_flight_time_s=args.max_flight_time, config_path=args.config,
                               ray_address=args.ray)
    except GridInterrupted as stop:  # the summary of what ran is written
        print(stop.result["table"])
        print(f"interrupted: {len(stop.result['failures'])} runs failed or not run; summary in "
              f"{args.out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(result["table"])
    for f in result["failures"]:
        print(f"failed: {f}", file=sys.stderr)
    return 0 if not result["failures"] else 1


# --- parser ------------------------------------------------------------------------------------


DRONE_HELP = "the drone backend (default sim, the simulator in --room)"
CONFIG_HELP = ("YAML with any part of the configuration tree, over the defaults "
               "(`monoexplore config show` prints the tree; a run folder's config.yaml works)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="monoexplore",
        description="Monocular autonomous exploration with a (simulated) AR.Drone 2.0.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    room_help = ("built-in room name (see `monoexplore rooms`), gen:N (the generated room of "
                 "seed N) or path to a room YAML file")  # fmt: skip

    s = sub.add_parser("rooms", help="list the built-in rooms, or generate a room file")
    s.set_defaults(func=cmd_rooms)
    rsub = s.add_subparsers(dest="rooms_command", metavar="ACTION")
    r = rsub.add_parser("list", help="list the built-in rooms (also: `rooms` alone)")
    r.set_defaults(func=cmd_rooms)
    r = rsub.add_parser("generate", help="write the procedurally generated room gen:N to a file")
    r.add_argument("--seed", type=_nonnegative_int, required=True, help="N (>= 0)")
    r.add_argument("--out", required=True, help="YAML file to write")
    r.add_argument("--force", action="store_true", help="overwrite an existing file")
    r.set_defaults(func=cmd_rooms_generate)

    s = sub.add_parser("check-room", help="validate a room file")
    s.add_argument("room", help=room_help)
    s.set_defaults(func=cmd_check_room)

    s = sub.add_parser("render", help="render the front camera's view at a pose")
    s.add_argument("--room", required=True, help=room_help)
    s.add_argument(
        "--pose", nargs=4, type=float, required=True, metavar=("X", "Y", "Z", "YAW"),
        help="world frame, metres and radians",
    )
    s.add_argument("--out", required=True, help="PNG file to write")
    s.set_defaults(func=cmd_render)

    s = sub.add_parser("demo", help="record the scripted survey of a room and draw it")
    s.add_argument("--room", default="airlab", help=room_help)
    s.add_argument("--seed", type=_nonnegative_int, default=1)
    s.add_argument("--out", default="runs/airlab")
    s.set_defaults(func=cmd_demo)

    def hardware_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--ports", default=None, metavar="P1,P2,P3",
                       help="tello: CMD,STATE,VIDEO (the drone's command port, this side's "
                       "state and video ports); ardrone: NAVDATA,VIDEO,AT (the drone's)")
        p.add_argument("--camera", default=None, metavar="CAMERA.yaml",
                       help="a hardware drone's calibration (ROS camera_info YAML, from "
                       "`monoexplore calibrate`) instead of the backend's default")

    s = sub.add_parser("record", help="record a EuRoC dataset: the simulator flying a scripted "
                       "trajectory (with ground truth), or a hardware drone's streams with its "
                       "motors off, carried by hand")
    s.add_argument("--room", default=None, help=room_help + " (the simulator only)")
    s.add_argument("--trajectory", default=None, choices=["survey", "rotation", "init"],
                   help="the simulator's scripted flight (required with --drone sim)")
    s.add_argument("--seconds", type=_flight_seconds, default=60.0, help="(0, 3600]")
    s.add_argument("--seed", type=_nonnegative_int, default=0)
    s.add_argument("--out", required=True, help="dataset folder to create")
    s.add_argument("--force", action="store_true", help="write over a folder that holds files")
    s.add_argument("--drone", default="sim", metavar="NAME[:HOST]", help=DRONE_HELP)
    hardware_args(s)
    s.set_defaults(func=cmd_record)

    strategies = ["dynamic", "circle", "star", "double_half_star", "nearest_frontier"]
    s = sub.add_parser("explore", help="fly an autonomous exploration mission (the main job)")
    s.add_argument("--room", default=None, help=room_help + " (default airlab). With a "
                   "hardware --drone: the measured room the drone takes off in, at the file's "
                   "start pose, used only to score the map after landing (default: none)")
    s.add_argument("--seed", type=_nonnegative_int, default=1)
    s.add_argument("--out", default=None, help="run folder (default runs/ROOM-STRATEGY-SEED)")
    s.add_argument("--strategy", default=None, choices=strategies,
                   help="exploration strategy (default: the config's explore.strategy, "
                   "dynamic)")
    s.add_argument("--max-flight-time", type=float, default=None, metavar="T",
                   help="land after T seconds of flight")
    s.add_argument("--blackout-at", type=float, default=None, metavar="S",
                   help="fault injection: black camera frames S seconds after take-off")
    s.add_argument("--blackout-s", type=float, default=2.0, help="blackout length (s)")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    s.add_argument("--drone", default="sim", metavar="NAME[:HOST]", help=DRONE_HELP)
    hardware_args(s)
    s.add_argument("--force", action="store_true", help="write over a run folder that holds files")
    s.set_defaults(func=cmd_explore)

    s = sub.add_parser("calibrate", help="camera intrinsics and distortion from chessboard "
                       "views (ROS camera_info YAML)")
    src = s.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", default=None, metavar="DIR", help="a folder of images")
    src.add_argument("--video", default=None, metavar="FILE", help="a video file")
    s.add_argument("--every", type=_positive_int, default=10,
                   help="with --video: use every N-th frame")
    s.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    s.add_argument("--square", type=_positive_float, required=True, metavar="M",
                   help="square side in metres")
    s.add_argument("--min-views", type=_positive_int, default=5)
    s.add_argument("--out", required=True, help="camera.yaml to write")
    s.add_argument("--force", action="store_true", help="write over an existing file")
    s.set_defaults(func=cmd_calibrate)

    s = sub.add_parser("config", help="the configuration tree")
    csub = s.add_subparsers(dest="config_cmd", required=True)
    c = csub.add_parser("show", help="print the effective tree (defaults, or FILE over them)")
    c.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    c.set_defaults(func=cmd_config_show)

    s = sub.add_parser("score", help="score a recorded run against a floor plan (and a true "
                       "trajectory): a hardware flight, or one through an emulator")
    s.add_argument("run", metavar="RUN_DIR", help="a run folder (report.json, run.mcap)")
    s.add_argument("--room", required=True, help="the floor plan: " + room_help)
    s.add_argument("--truth", default=None, metavar="LOG",
                   help="the true trajectory, TUM with unix times (emulate --truth LOG; "
                   "LOG.json beside it gives the emulator's contacts)")
    s.add_argument("--out", default=None, help="folder for the scored report (default "
                   "RUN_DIR/scored)")
    s.set_defaults(func=cmd_score)

    s = sub.add_parser("replay", help="replay a run.mcap through the exploration manager")
    s.add_argument("recording", help="run.mcap written by `monoexplore explore`")
    s.set_defaults(func=cmd_replay)

    s = sub.add_parser("station", help="the ground station: a live web GUI to watch and "
                       "command the drone (or replay a recording)")
    s.add_argument("--room", default="airlab", help=room_help)
    s.add_argument("--seed", type=_nonnegative_int, default=1)
    s.add_argument("--host", default="127.0.0.1", help="listen address (default localhost only)")
    s.add_argument("--port", type=int, default=8765)
    s.add_argument("--out", default=None, help="folder for run.mcap (default a temp folder)")
    s.add_argument("--replay", default=None, metavar="RUN.MCAP",
                   help="serve a recorded flight with a time slider instead")
    s.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    s.add_argument("--drone", default="sim", metavar="NAME[:HOST]", help=DRONE_HELP)
    hardware_args(s)
    s.set_defaults(func=cmd_station)

    s = sub.add_parser("emulate", help="a drone's own protocol in front of the simulator, on "
                       "the wall clock (to test a hardware backend without the drone)")
    esub = s.add_subparsers(dest="emulated", required=True, metavar="DRONE")
    def emulator_args(e: argparse.ArgumentParser, ports: str, metavar: str, what: str) -> None:
        e.add_argument("--room", default="airlab", help=room_help)
        e.add_argument("--seed", type=_nonnegative_int, default=1)
        e.add_argument("--host", default="127.0.0.1", help="address to listen on")
        e.add_argument("--ports", default=ports, metavar=metavar, help=what)
        e.add_argument("--loss", type=float, default=0.0, help="datagram loss probability")
        e.add_argument("--delay-ms", type=float, default=0.0)
        e.add_argument("--jitter-ms", type=float, default=0.0)
        e.add_argument("--reorder", type=float, default=0.0, help="reordering probability")
        e.add_argument("--truth", default=None, metavar="FILE",
                       help="write the emulated drone's true trajectory (TUM) and FILE.json")
        e.add_argument("--seconds", type=_positive_float, default=None,
                       help="stop after S seconds (default: until Ctrl-C)")

    e = esub.add_parser("tello", help="the Tello SDK 2.0 (UDP commands, state, H.264 video)")
    emulator_args(e, "8889,8890,11111", "CMD,STATE,VIDEO",
                  "command port (here), state and video ports (the client's)")
    e.add_argument("--fps", type=_positive_float, default=30.0)
    e.set_defaults(func=cmd_emulate_tello)

    e = esub.add_parser("ardrone", help="the AR.Drone 2.0 (AT commands, navdata, PaVE video)")
    emulator_args(e, "5554,5555,5556", "NAVDATA,VIDEO,AT",
                  "navdata (UDP), video (TCP), AT commands (UDP); faults act on navdata")
    e.set_defaults(func=cmd_emulate_ardrone)

    s = sub.add_parser("drone", help="a drone backend on the ground: connect and measure")
    dsub = s.add_subparsers(dest="drone_cmd", required=True, metavar="ACTION")
    d = dsub.add_parser("check", help="connect, stream a few seconds without taking off, "
                        "print battery, video fps, decode time, navdata rate, link latency")
    d.add_argument("--drone", required=True, metavar="NAME[:HOST]", help=DRONE_HELP)
    hardware_args(d)
    d.add_argument("--seconds", type=_positive_float, default=5.0)
    d.add_argument("--json", default=None)
    d.set_defaults(func=cmd_drone_check)

    s = sub.add_parser("identify", help="fit the EKF motion model to a recorded flight")
    s.add_argument("--dataset", required=True, help="a folder written by `monoexplore record`")
    s.add_argument("--json", default=None)
    s.set_defaults(func=cmd_identify)

    bench = sub.add_parser("bench", help="benchmarks (write JSON)")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    b = bsub.add_parser("render", help="camera rendering time per frame")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--frames", type=int, default=300)
    b.add_argument("--seed", type=_nonnegative_int, default=0)
    b.add_argument("--json", default=None, help="write the result here")
    b.set_defaults(func=cmd_bench_render)

    b = bsub.add_parser("planner", help="exploration planner time per decision")
    b.add_argument("--json", default=None)
    b.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    b.set_defaults(func=cmd_bench_planner)

    b = bsub.add_parser("control", help="closed-loop hold/square/dead-reckoning figures")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--seed", type=_nonnegative_int, default=1)
    b.add_argument("--tum-defaults", action="store_true", help="tum_ardrone's motion constants")
    b.add_argument("--json", default=None)
    b.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    b.set_defaults(func=cmd_bench_control)

    b = bsub.add_parser("slam", help="SLAM accuracy and speed on a recorded trajectory")
    b.add_argument("--room", default=None,
                   help=room_help + " (default airlab; a --dataset decides its own)")
    b.add_argument("--trajectory", default=None, choices=["survey", "rotation", "init"],
                   help="default survey; a --dataset decides its own")
    b.add_argument("--keyframe-policy", default=None, choices=["orientation", "ptam"],
                   help="override the config's slam.keyframe_policy (default orientation)")
    b.add_argument("--dataset", default=None, help="reuse a recorded dataset folder")
    b.add_argument("--inline-mapper", action="store_true", help="run the mapper inline")
    b.add_argument("--json", required=True)
    b.add_argument("--config", default=None, metavar="FILE",
                   help=CONFIG_HELP + "; its slam part is benchmarked")
    b.set_defaults(func=cmd_bench_slam)

    b = bsub.add_parser("loop", help="CPU per stage of the whole mission loop on a scripted "
                        "flight")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--seconds", type=_positive_float, default=60.0,
                   help="flight time of the scripted (star) mission")
    b.add_argument("--seed", type=_nonnegative_int, default=1)
    b.add_argument("--json", default=None, help="write the result here")
    b.add_argument("--out", default=None, help="keep the run folder here (default: none kept)")
    b.add_argument("--force", action="store_true", help="write over a run folder that holds files")
    b.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    b.add_argument("--quiet", action="store_true", help="no progress line")
    b.set_defaults(func=cmd_bench_loop)

    b = bsub.add_parser("explore", help="missions over rooms x strategies x seeds")
    b.add_argument("--rooms", default="airlab",
                   help="comma-separated rooms: names, paths, gen:N, ranges gen:A-B")
    b.add_argument("--strategies", default=",".join(strategies))
    b.add_argument("--seeds", type=_seeds, default=[1], help="N (= 1..N) or a list 1,2,3")
    b.add_argument("--json", default=None)
    b.add_argument("--out", default="runs/bench_explore")
    b.add_argument("--jobs", type=_nonnegative_int, default=2,
                   help="parallel missions (<= cores; 0 = inline)")
    b.add_argument("--force", action="store_true", help="write over a folder that holds files")
    b.add_argument("--max-flight-time", type=float, default=None, metavar="T")
    b.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    b.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the missions as Ray tasks: a local Ray with --jobs CPUs, or the "
                   "cluster at ADDRESS (ray://host:10001, or auto)")
    b.set_defaults(func=cmd_bench_explore)

    b = bsub.add_parser("faults", help="one mission per (fault, room, seed): the reliability "
                        "matrix (issue 14)")
    b.add_argument("--rooms", default="airlab",
                   help="comma-separated rooms: names, paths, gen:N, ranges gen:A-B")
    b.add_argument("--faults", default="all", help="all, or a comma list of catalogue names")
    b.add_argument("--seeds", type=_seeds, default=[1], help="N (= 1..N) or a list 1,2,3")
    b.add_argument("--at", type=float, default=40.0, metavar="S",
                   help="flight time at which each fault starts (s)")
    b.add_argument("--json", default=None)
    b.add_argument("--out", default="runs/bench_faults")
    b.add_argument("--jobs", type=_nonnegative_int, default=2,
                   help="parallel missions (<= cores; 0 = inline)")
    b.add_argument("--force", action="store_true", help="write over a folder that holds files")
    b.add_argument("--max-flight-time", type=float, default=120.0, metavar="T")
    b.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    b.set_defaults(func=cmd_bench_faults)

    b = bsub.add_parser("station-load", help="the ground station under load beside a live "
                        "simulated mission: churning viewers + a stalled client vs none "
                        "(issue 14)")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--seed", type=_nonnegative_int, default=1)
    b.add_argument("--seconds", type=_positive_float, default=60.0,
                   help="flight time measured in each of the two missions")
    b.add_argument("--viewers", type=_positive_int, default=20,
                   help="churning viewers in the loaded mission (plus one stalled client)")
    b.add_argument("--viewer-pause", type=float, default=0.0, metavar="S",
                   help="each viewer waits S seconds between two sessions (default 0: they "
                   "reconnect at once, as fast as they can)")
    b.add_argument("--json", required=True, help="write the result here")
    b.add_argument("--config", default=None, metavar="FILE", help=CONFIG_HELP)
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    b.set_defaults(func=cmd_bench_station_load)
    return p


def cmd_bench_faults(args: argparse.Namespace) -> int:
    import math

    from monoexplore.bench.faults import bench_faults, fault_names
    from monoexplore.errors import ConfigError
    from monoexplore.world import expand_room_specs

    for flag, v in (("--at", args.at), ("--max-flight-time", args.max_flight_time)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{flag} must be a positive number of seconds, got {v}")
    rooms = expand_room_specs(args.rooms.split(","))
    names = fault_names(args.faults)
    _out_dir(args.out, args.force)
    result = bench_faults(rooms, names, args.seeds, args.json, args.out, jobs=args.jobs,
                          max_flight_time_s=args.max_flight_time, at_s=args.at,
                          config_path=args.config)
    print(result["table"])
    bad = [r for r in result["runs"] if r["unhandled_exception"] or not r["report_written"]
           or not r["recording_ok"] or (r["collisions"] or 0) > 0]
    for r in bad:
        print(f"not clean: {r}", file=sys.stderr)
    return 0 if not bad else 1


def cmd_bench_station_load(args: argparse.Namespace) -> int:
    import math

    from monoexplore.bench.station_load import bench_station_load
    from monoexplore.errors import ConfigError
    from monoexplore.mission.config import load_mission_config
    from monoexplore.world import load_room

    if not (math.isfinite(args.viewer_pause) and args.viewer_pause >= 0):
        raise ConfigError(f"--viewer-pause must be >= 0 seconds, got {args.viewer_pause}")
    load_mission_config(args.config)  # before any mission: a bad file flies nothing
    load_room(args.room)  # an unknown room is refused before the first mission starts
    result = bench_station_load(args.room, args.seed, args.seconds, args.viewers, args.json,
                                config_path=args.config, progress=not args.quiet,
                                viewer_pause_s=args.viewer_pause)
    table = result.pop("table")
    _print_json(result)
    print(table)
    return 0 if result["bound"]["station_bound_kept"] else 1


def _tello_ports(text: str):
    from monoexplore.backends.tello.protocol import TelloPorts
    from monoexplore.errors import ConfigError

    try:
        cmd, state, video = (int(p) for p in text.split(","))
    except ValueError:
        raise ConfigError(f"--ports {text!r}: need three port numbers CMD,STATE,VIDEO") from None
    return TelloPorts(cmd, state, video)


def _serve(emu, seconds: float | None) -> int:
    """Run an emulator until ``seconds`` or Ctrl-C/SIGTERM; print its summary either way."""
    try:
        emu.run(seconds)
    finally:
        summary = emu.summary()
        emu.close()
        print(json.dumps(summary), flush=True)
    return 0


def _ardrone_ports(text: str):
    from monoexplore.backends.ardrone.protocol import ArdronePorts
    from monoexplore.errors import ConfigError

    try:
        nav, video, at = (int(p) for p in text.split(","))
    except ValueError:
        raise ConfigError(f"--ports {text!r}: need three port numbers NAVDATA,VIDEO,AT"
                          ) from None
    return ArdronePorts(nav, video, at)


def cmd_emulate_ardrone(args: argparse.Namespace) -> int:
    from pathlib import Path

    from monoexplore.emulate.ardrone import ArdroneEmulator
    from monoexplore.emulate.link import LinkFaults

    faults = LinkFaults(args.loss, args.delay_ms, args.jitter_ms, args.reorder, args.seed)
    emu = ArdroneEmulator(args.room, args.seed, args.host, _ardrone_ports(args.ports), faults,
                          truth_log=Path(args.truth) if args.truth else None)
    p = emu.ports
    print(f"ardrone emulator on {args.host} (room {args.room}, seed {args.seed}): navdata "
          f"udp:{p.navdata}, video tcp:{p.video}, AT udp:{p.at}; Ctrl-C stops", flush=True)
    return _serve(emu, args.seconds)


def cmd_emulate_tello(args: argparse.Namespace) -> int:
    from pathlib import Path

    from monoexplore.emulate.link import LinkFaults
    from monoexplore.emulate.tello import TelloEmulator

    faults = LinkFaults(args.loss, args.delay_ms, args.jitter_ms, args.reorder, args.seed)
    emu = TelloEmulator(args.room, args.seed, args.host, _tello_ports(args.ports), faults,
                        fps=args.fps, truth_log=Path(args.truth) if args.truth else None)
    host, port = emu.address
    print(f"tello emulator on {host}:{port} (room {args.room}, seed {args.seed}); "
          f"state -> :{emu.ports.state}, video -> :{emu.ports.video}; Ctrl-C stops",
          flush=True)
    return _serve(emu, args.seconds)


def _backend_options(args: argparse.Namespace) -> dict[str, object]:
    """A hardware backend's ``--ports`` and ``--camera`` (checked before anything opens)."""
    from monoexplore.backends import parse_drone_spec
    from monoexplore.errors import ConfigError

    options: dict[str, object] = {}
    ports, camera = getattr(args, "ports", None), getattr(args, "camera", None)
    name, _ = parse_drone_spec(args.drone)
    if (ports is not None or camera is not None) and name == "sim":
        raise ConfigError("--ports and --camera are for a hardware --drone (tello, ardrone); "
                          "the simulator's camera is the run config's")
    if camera is not None:
        from monoexplore.geometry.camera import CameraModel

        options["camera"] = CameraModel.load_yaml(camera)
    if ports is not None and name == "tello":
        from monoexplore.backends.tello.drone import TelloConfig

        options["tello_config"] = TelloConfig(ports=_tello_ports(ports))
    elif ports is not None and name == "ardrone":
        from monoexplore.backends.ardrone.drone import ArdroneConfig

        options["ardrone_config"] = ArdroneConfig(ports=_ardrone_ports(ports))
    return options


def cmd_drone_check(args: argparse.Namespace) -> int:
    from pathlib import Path

    from monoexplore.backends.check import drone_check
    from monoexplore.eval.report import atomic_write

    result = drone_check(args.drone, args.seconds, **_backend_options(args))
    for k in ("backend", "battery_pct", "video_fps", "image_size", "decode_ms_p50",
              "camera_latency_ms_p50", "wire_latency_ms_p50", "navdata_hz", "altimeter_hz",
              "command_rtt_ms_p50", "connect_s"):
        note = ""
        if k.endswith("latency_ms_p50") and result[k] is None:
            note = "  (measured only against our emulators: a real drone stamps no frames)"
        print(f"{k:22s} {result[k]}{note}")
    if args.json:
        atomic_write(Path(args.json), json.dumps(result, indent=2) + "\n")
    return 0


def run(args: argparse.Namespace) -> int:
    func: Callable[[argparse.Namespace], int] = args.func
    return func(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point with the single error boundary."""
    import contextlib
    import signal

    from monoexplore.errors import MonoexploreError

    parser = build_parser()
    args = parser.parse_args(argv)

    def _sigterm(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    with contextlib.suppress(ValueError):  # ValueError: not the main thread
        signal.signal(signal.SIGTERM, _sigterm)  # SIGTERM behaves like Ctrl-C
    try:
        return run(args)
    except MonoexploreError as exc:
        print(f"monoexplore: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("monoexplore: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
