"""The mission's topics beyond the project table (``bus/topics.py``): added with
``TopicRegistry.extended`` so the shared table stays as it is."""

from __future__ import annotations

import dataclasses
from typing import Any

from monoexplore.bus import TopicRegistry, TopicSpec, default_registry
from monoexplore.messages import Event, Path, PointCloud, PoseStamped, SlamReport

SLAM_STATUS = TopicSpec(
    "/slam/status", SlamReport, 30.0, True, 0.5, min_rate_hz=10.0, publisher="slam",
    subscribers=("fusion", "explore", "communication", "station"),
    description="per frame: SLAM state/quality/map_id/tracked/has_pose/events (the pose is "
                "on /slam/pose, same stamp)")
SLAM_MAP = TopicSpec(
    "/slam/map", PointCloud, None, False, None, publisher="slam", subscribers=("fusion", "station"),
    description="the whole SLAM map in the SLAM's own frame and scale (not recorded: "
                "/slam/points carries it in the map frame)")
MISSION_STATE = TopicSpec(
    "/mission/state", Event, None, True, None, publisher="communication",
    subscribers=("station",),
    description="mission state transitions (thesis Fig. 4.7): a MissionTransition "
                "(mission/state_machine.py) at both ends")

PLANNER_PATH = TopicSpec(
    "/planner/path", Path, None, True, None, publisher="explore",
    subscribers=("communication",),
    description="the planned path to the next target (nearest_frontier), before its "
                "SENDING_ACTION (same header seq)")

SLAM_SEEN = TopicSpec(
    "/slam/seen", PointCloud, 5.0, False, None, publisher="slam", subscribers=("fusion",),
    description="the map points measured in one good frame (SLAM frame, at most every "
                "view period): lines of sight from that frame's camera")
VIEW_ORIGIN = TopicSpec(
    "/slam/view_origin", PoseStamped, 5.0, True, None, publisher="fusion",
    subscribers=("explore", "perception"),
    description="the camera pose (map frame) of the frame whose points /slam/view_points "
                "carries (same stamp)")
VIEW_POINTS = TopicSpec(
    "/slam/view_points", PointCloud, 5.0, True, None, publisher="fusion",
    subscribers=("explore", "perception"),
    description="/slam/seen in the map frame: the free-space rays end at these points")

BLANK_VIEW = TopicSpec(
    "/perception/blank_view", Event, 10.0, True, None, publisher="perception",
    subscribers=("explore",),
    description="share of textureless blocks in the bottom-centre of the image (issue 11): "
                "a plain surface close ahead")

FLOOR_POINTS = TopicSpec(
    "/perception/floor_points", PointCloud, 5.0, True, None, publisher="perception",
    subscribers=("explore",),
    description="floor points (map frame) proven by the floor-plane test of the frame whose "
                "camera /slam/view_origin carries (same stamp; issue 11)")

GROUND_COMMAND = TopicSpec(
    "/ground/command", Event, None, True, None, publisher="communication",
    subscribers=("communication", "station"),
    description="operator commands (TakeOff/Start/Land/Emergency, accepted or refused) and "
                "the communication node's answers (mission/commands.py)")


#: sensor topic -> the capability that gives its rate (issue 12: a backend declares them)
_SENSOR_RATES = {"/drone/image": "camera_rate_hz", "/drone/navdata": "navdata_rate_hz",
                 "/drone/altimeter": "altimeter_rate_hz"}
#: a sensor is stale after this many of its periods (at least the table's own limit)
STALE_PERIODS = 2.5


def sensor_spec(spec: TopicSpec, rate_hz: float) -> TopicSpec:
    """``spec`` for a drone that delivers it at ``rate_hz``: stale after ``STALE_PERIODS``
    periods but never sooner than the table says, the minimum rate at most half the rate
    (the table's rows are the simulator's: at its rates nothing changes -- tested)."""
    stale = None if spec.stale_after_s is None else max(spec.stale_after_s,
                                                        STALE_PERIODS / rate_hz)
    low = None if spec.min_rate_hz is None else min(spec.min_rate_hz, 0.5 * rate_hz)
    return dataclasses.replace(spec, rate_hz=float(rate_hz), stale_after_s=stale,
                               min_rate_hz=low)


def mission_registry(capabilities: Any | None = None) -> TopicRegistry:
    """The mission's topics; with a backend's ``capabilities`` (``DroneCapabilities``), the
    drone's sensor topics at the rates it declares (a Tello's 10 Hz state is not stale at
    the AR.Drone's 0.1 s)."""
    base = default_registry()
    if capabilities is not None:
        base = TopicRegistry(
            sensor_spec(spec, getattr(capabilities, _SENSOR_RATES[spec.name]))
            if spec.name in _SENSOR_RATES else spec for spec in base.values())
    return base.extended(SLAM_STATUS, SLAM_MAP, MISSION_STATE, PLANNER_PATH, GROUND_COMMAND,
                         SLAM_SEEN, VIEW_ORIGIN, VIEW_POINTS, BLANK_VIEW, FLOOR_POINTS)
