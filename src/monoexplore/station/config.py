"""The ground station's one frozen config (ours: the thesis's Qt GUI had no parameters)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from monoexplore.errors import ConfigError


@dataclass(frozen=True)
class StationConfig:
    host: str = "127.0.0.1"  # localhost only unless told otherwise (issue 7, security)
    port: int = 8765
    telemetry_hz: float = 10.0  # drone + SLAM panels
    camera_hz: float = 10.0  # JPEG frames to the browser (the camera runs at 30 Hz)
    map_hz: float = 2.0  # occupancy grid + path (sent only when changed)
    cloud_hz: float = 1.0  # 3-D map points + trajectory (sent only when changed)
    jpeg_quality: int = 70
    max_cloud_points: int = 4000  # sub-sampled beyond this
    max_features: int = 400  # projected map points drawn on the camera image
    trajectory_spacing_s: float = 0.5  # one trajectory point this often
    max_trajectory_points: int = 5000
    send_period_s: float = 0.05  # each client's sender looks for newer payloads this often
    write_limit_bytes: int = 65536  # websockets' send-buffer high-water mark per client
    realtime_factor: float = 1.0  # live: simulated seconds per wall second, at most
    probe_period_s: float = 0.5  # live: mission-thread snapshot of non-bus figures (recorded)
    feature_pose_age_s: float = 0.1  # replay overlay: EKF pose at most this far from the frame
    # (issue 14) commands without a valid token handed to the mission (logged and recorded
    # there one by one) at most this many a second; beyond it the server refuses them itself
    # and the next logged one carries the count -- viewers in a reconnect loop cannot load
    # the mission's thread (20 of them: ~620 refused commands a second)
    refused_log_per_s: float = 5.0
    # (issue 14) the web server runs in a process of its own (station/server_process.py): no
    # viewer's handshake or message runs in the mission's interpreter. Its CPU priority is
    # lowered by this much (os.nice): on a shared machine the drone's loop comes first and a
    # viewer's frames come late instead. An operator's command waits at most this long for
    # the mission's answer.
    server_nice: int = 10
    # (issue 14) new viewer sessions (no session token) admitted a second, bursts of one
    # second's worth; beyond it the handshake is refused with 503 before any payload is sent
    viewer_sessions_per_s: float = 20.0
    command_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("telemetry_hz", "camera_hz", "map_hz", "cloud_hz", "trajectory_spacing_s",
                     "send_period_s", "realtime_factor", "probe_period_s",
                     "feature_pose_age_s", "refused_log_per_s", "command_timeout_s",
                     "viewer_sessions_per_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"station.{name} must be a positive number, got {v!r}")
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"station.port must be in 0..65535, got {self.port!r}")
        if not (isinstance(self.server_nice, int) and 0 <= self.server_nice <= 19):
            raise ConfigError(f"station.server_nice must be an integer in 0..19, got "
                              f"{self.server_nice!r}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError("station.jpeg_quality must be in 1..100")
        for name in ("max_cloud_points", "max_features", "max_trajectory_points",
                     "write_limit_bytes"):
            if getattr(self, name) < 1:
                raise ConfigError(f"station.{name} must be >= 1")
