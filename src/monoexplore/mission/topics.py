"""The mission's topics beyond the project table (``bus/topics.py``): added with
``TopicRegistry.extended`` so the shared table stays as it is."""

from __future__ import annotations

from monoexplore.bus import TopicRegistry, TopicSpec, default_registry
from monoexplore.messages import Event, Path, PointCloud, PoseStamped

SLAM_STATUS = TopicSpec(
    "/slam/status", Event, 30.0, True, 0.5, min_rate_hz=10.0, publisher="slam",
    subscribers=("fusion", "explore", "communication", "station"),
    description="per frame: SLAM quality/state/map_id/tracked (the pose is on /slam/pose)")
SLAM_MAP = TopicSpec(
    "/slam/map", PointCloud, None, False, None, publisher="slam", subscribers=("fusion", "station"),
    description="the whole SLAM map in the SLAM's own frame and scale (not recorded: "
                "/slam/points carries it in the map frame)")
MISSION_STATE = TopicSpec(
    "/mission/state", Event, None, True, None, publisher="communication",
    subscribers=("station",), description="mission state transitions (thesis Fig. 4.7)")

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


def mission_registry() -> TopicRegistry:
    return default_registry().extended(SLAM_STATUS, SLAM_MAP, MISSION_STATE, PLANNER_PATH,
                                       GROUND_COMMAND, SLAM_SEEN, VIEW_ORIGIN, VIEW_POINTS,
                                       BLANK_VIEW, FLOOR_POINTS)
