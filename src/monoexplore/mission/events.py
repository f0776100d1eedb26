"""The names of the mission's ``/events`` (one place: the nodes that publish them, the
executive that reads them, replay and the scoring all take them from here)."""

SLAM_RESET, NOTHING_TO_EXPLORE = "slam_reset", "nothing_to_explore"
TASK_FAILED = "task_failed"  # tracking lost on the way: the target is not explorable either
BLANK_VIEW_CONFLICT = "blank_view_conflict"  # a plain surface seen where the map was free
BLIND_TURN = "blind_turn"  # (issue 11) a turn on the spot goes on with tracking lost
BLIND_TURN_END = "blind_turn_end"  # ... and ended: tracking regained, or the recovery starts
LOOK_FAILED = "look_failed"  # a blind turn's heading gave nothing: do not look there again
FAULT = "fault"  # (issue 14) an injected fault started or ended (faults.inject)
DRONE_LINK = "drone_link"  # (issue 15) a hardware backend's link: lost, landing on it, back
SPEED_BRAKE = "speed_brake"  # (issue 14) faster than brake_speed_mps: the firmware hover brakes
# (issue 14) the disturbance observer's estimate crossed its engage / release threshold
DISTURBANCE_ENGAGED = "disturbance_engaged"
DISTURBANCE_RELEASED = "disturbance_released"
NAVDATA_CORRECTED = "navdata_corrected"  # (issue 14) velocities replaced by the spike guard
FRAME_REJECTED = "frame_rejected"  # (issue 14) the SLAM refused a frame: dropped
DRONE_COMMAND = "drone_command"  # the communication node -> the drone node (a DroneCommand)
POSE_INCONSISTENT_EVENT = "pose_inconsistent"  # (issue 11) the pose moved unlike the odometry
LANDING_TO_FLOOR = "landing_to_floor"  # (issue 11) over a raised surface: fly back, then land
