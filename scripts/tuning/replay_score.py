"""Score exploration-map settings offline on recorded missions (issue 11: tune on training
rooms, report on test rooms).

    python scripts/tuning/replay_score.py RUN_DIR [RUN_DIR ...] --room ROOM \
        [--set raycast.clear_max_height_m=0.5 --set ...] [--json OUT]

Each run's recorded SLAM clouds, fused poses, SLAM status and map events are replayed in
order through a fresh exploration node (the same ``ExplorationNode`` + ``Planner`` the
mission runs, with the ExploreConfig overrides given by ``--set``), and the final grid is
scored against the room (DESIGN §5) from the room's take-off pose. The drone's path is the
recorded one, so only the map-building settings change between variants. ``--room`` is
the room the runs flew (a name, a path or gen:N); with several runs, all must share it.
Only evaluation code reads the room; the replayed node sees only recorded messages.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

from monoexplore.bus import Bus
from monoexplore.bus.reader import read_recording
from monoexplore.clock import SimClock
from monoexplore.config import from_mapping
from monoexplore.eval import GridEvaluator
from monoexplore.explore import Planner
from monoexplore.explore.config import ExploreConfig
from monoexplore.explore.floor_view import FloorViewConfig
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.messages import Header
from monoexplore.mission.nodes import ExplorationNode, FloorViewNode
from monoexplore.mission.topics import mission_registry
from monoexplore.viz.map_figure import save_map_figure
from monoexplore.world import load_room

TOPICS = ("/slam/points", "/ekf/pose", "/slam/status", "/events", "/slam/view_origin",
          "/drone/altimeter",
          "/slam/view_points")


def overrides(pairs: list[str]) -> dict:
    """``a.b=1`` pairs -> nested mapping (values parsed as YAML scalars)."""
    out: dict = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = yaml.safe_load(value)
    return out


def replay_run(mcap: Path, cfg: ExploreConfig, view_period_ms: int = 200,
               floor: FloorViewConfig | None = None, until_s: float | None = None
               ) -> tuple[Planner, tuple[float, float] | None]:
    """The replayed planner and the last fused (x, y) of the replay."""
    clock = SimClock()
    bus = Bus(clock, mission_registry())
    planner = Planner(cfg)
    topics = (*TOPICS, "/perception/floor_points")  # as recorded (no --floor)
    if floor is not None and not floor.enabled:
        topics = TOPICS  # --floor enabled=false: without floor points
    elif floor is not None:  # before the exploration node: it answers views
        FloorViewNode(bus, ardrone_front_camera(), floor)
        topics = (*TOPICS, "/drone/image")  # recomputed from the recorded frames
    node = ExplorationNode(bus, planner, view_period_ms * 1_000_000)
    node.active = True  # the recorded mission asked for its first task after autoInit
    t0, xy = None, None
    for m in read_recording(mcap, topics):
        t0 = m.log_time_ns if t0 is None else t0
        if until_s is not None and (m.log_time_ns - t0) * 1e-9 > until_s:
            break
        clock.set_ns(max(clock.now_ns(), m.log_time_ns))
        bus.publish(m.topic, m.msg)
        if m.topic == "/ekf/pose":
            xy = (float(m.msg.position[0]), float(m.msg.position[1]))
    return planner, xy


def reachable_m2(planner: Planner, xy: tuple[float, float] | None) -> float | None:
    """Floor area the planner's path rule reaches from ``xy`` (the last fused pose): cells
    free or flown, ``targets.path_clearance_m`` from obstacles and
    ``targets.path_unknown_clearance_m`` from unknown space (or as close as ``xy`` is),
    8-connected to it -- where a frontier may be flown to. None without a pose."""
    if xy is None:
        return None
    maps, t = planner.maps(), planner.config.targets
    start = maps.geometry.cell_of(*xy)
    if not maps.geometry.inside(*start):
        return 0.0
    free = (maps.known_free | maps.visited) & ~maps.obstacle
    trav = (free & (maps.dist_obj_m >= min(t.path_clearance_m, maps.dist_obj_m[start]))
            & (maps.dist_unk_m >= min(t.path_unknown_clearance_m, maps.dist_unk_m[start])))
    trav[start] = True
    labels, _ = ndimage.label(trav, structure=np.ones((3, 3), bool))
    return round(float((labels == labels[start]).sum()) * maps.geometry.resolution_m**2, 2)


def score(room, planner: Planner, xy: tuple[float, float] | None = None) -> dict:
    ev = GridEvaluator(room, tuple(room.start.position), room.start.yaw)
    m = ev(planner.occupancy_msg(Header(0, 0, "map")))
    return {"coverage": round(m.coverage, 4), "free_precision": round(m.free_precision, 4),
            "occupied_precision": round(m.occupied_precision, 4),
            "proven_free_m2": round(planner.proven_free_m2(), 2),
            "reachable_m2": reachable_m2(planner, xy)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--room", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--until", type=float, help="stop the replay this many seconds in")
    ap.add_argument("--png", type=Path, help="save the replayed map over the floor plan "
                    "(one run: this file; several: RUN.png beside it)")
    ap.add_argument("--floor", action="append", default=[], metavar="KEY=VALUE",
                    help="floor-view overrides (floor-plane test on the recorded images); "
                         "'enabled=true' turns it on")
    args = ap.parse_args()
    cfg = from_mapping(ExploreConfig, overrides(args.set))
    floor = from_mapping(FloorViewConfig, overrides(args.floor)) if args.floor else None
    room = load_room(args.room)
    rows = []
    for run in args.runs:
        planner, xy = replay_run(run / "run.mcap", cfg, floor=floor, until_s=args.until)
        row = {"run": str(run), **score(room, planner, xy)}
        if args.png:
            out = args.png if len(args.runs) == 1 else args.png.with_name(
                f"{args.png.stem}-{run.name}.png")
            save_map_figure(room, planner.occupancy_msg(Header(0, 0, "map")), np.zeros((0, 2)),
                            tuple(room.start.position[:2]), room.start.yaw, out, str(run),
                            metrics=GridEvaluator(room, tuple(room.start.position),
                                                  room.start.yaw)(
                                planner.occupancy_msg(Header(0, 0, "map"))))
        rows.append(row)
        print(json.dumps(row))
    if args.json:
        args.json.write_text(json.dumps({"set": args.set, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
