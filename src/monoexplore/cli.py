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
from collections.abc import Callable, Sequence

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


def _print_json(result: dict) -> None:
    print(json.dumps(result, indent=2, sort_keys=False))


# --- commands ----------------------------------------------------------------------------------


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
    from monoexplore.sim.record import record_dataset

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

    _print_json(bench_planner(args.json))
    return 0


def cmd_bench_slam(args: argparse.Namespace) -> int:
    from monoexplore.bench.slam import bench_slam

    result = bench_slam(
        args.room,
        args.trajectory,
        args.json,
        keyframe_policy=args.keyframe_policy,
        dataset_dir=args.dataset,
        inline_mapper=args.inline_mapper,
    )
    _print_json(result)
    return 0


def cmd_bench_control(args: argparse.Namespace) -> int:
    from monoexplore.bench.control import bench_control

    _print_json(bench_control(args.room, args.seed, args.tum_defaults, args.json))
    return 0


def cmd_main(args: argparse.Namespace) -> int:
    from monoexplore.sim.record import main_job

    _print_json(main_job(args.room, args.out, seed=args.seed))
    return 0


# --- parser ------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="monoexplore",
        description="Monocular autonomous exploration with a (simulated) AR.Drone 2.0.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    room_help = "built-in room name (see `monoexplore rooms`) or path to a room YAML file"

    s = sub.add_parser("rooms", help="list the built-in rooms")
    s.set_defaults(func=cmd_rooms)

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

    s = sub.add_parser("record", help="fly a scripted trajectory and record a EuRoC dataset")
    s.add_argument("--room", required=True, help=room_help)
    s.add_argument("--trajectory", required=True, choices=["survey", "rotation", "init"])
    s.add_argument("--seconds", type=float, default=60.0)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True, help="dataset folder to create")
    s.set_defaults(func=cmd_record)

    s = sub.add_parser("main", help="the README's main job on a built-in room")
    s.add_argument("--room", default="airlab", help=room_help)
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--out", default="runs/airlab")
    s.set_defaults(func=cmd_main)

    bench = sub.add_parser("bench", help="benchmarks (write JSON)")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    b = bsub.add_parser("render", help="camera rendering time per frame")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--frames", type=int, default=300)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--json", default=None, help="write the result here")
    b.set_defaults(func=cmd_bench_render)

    b = bsub.add_parser("planner", help="exploration planner time per decision")
    b.add_argument("--json", default=None)
    b.set_defaults(func=cmd_bench_planner)

    b = bsub.add_parser("control", help="closed-loop hold/square/dead-reckoning figures")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--tum-defaults", action="store_true", help="tum_ardrone's motion constants")
    b.add_argument("--json", default=None)
    b.set_defaults(func=cmd_bench_control)

    b = bsub.add_parser("slam", help="SLAM accuracy and speed on a recorded trajectory")
    b.add_argument("--room", default="airlab", help=room_help)
    b.add_argument("--trajectory", default="survey", choices=["survey", "rotation", "init"])
    b.add_argument("--keyframe-policy", default="orientation", choices=["orientation", "ptam"])
    b.add_argument("--dataset", default=None, help="reuse a recorded dataset folder")
    b.add_argument("--inline-mapper", action="store_true", help="run the mapper inline")
    b.add_argument("--json", required=True)
    b.set_defaults(func=cmd_bench_slam)
    return p


def run(args: argparse.Namespace) -> int:
    func: Callable[[argparse.Namespace], int] = args.func
    return func(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point with the single error boundary."""
    from monoexplore.errors import MonoexploreError

    parser = build_parser()
    args = parser.parse_args(argv)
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
