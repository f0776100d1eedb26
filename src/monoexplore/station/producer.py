"""Builds the page's payloads from a session's tap at the configured rates (its own thread)."""

from __future__ import annotations

import base64
import json
import math
import threading
import time
from typing import Any, Protocol

import numpy as np

from monoexplore.bus import Bus
from monoexplore.geometry.camera import CameraModel
from monoexplore.messages import Navdata
from monoexplore.mission.nodes import T_from_pose
from monoexplore.station import payloads as pl
from monoexplore.station.config import StationConfig
from monoexplore.station.hub import Hub
from monoexplore.station.tap import RATE_TOPICS, StationTap


class Session(Protocol):
    mode: str
    tap: StationTap
    camera: CameraModel

    def advance(self) -> None: ...

    def extras(self) -> dict[str, Any]: ...

    def camera_frame(self) -> tuple[bytes, int] | None: ...


def _f(v: object, nd: int = 3) -> float | None:
    return round(float(v), nd) if isinstance(v, int | float) and math.isfinite(v) else None


def drone_panel(nav: Navdata | None, alt_m: float | None, ekf_z: float | None) -> dict:
    if nav is None:
        return {"battery_pct": None, "flight_state": None}
    return {"battery_pct": _f(nav.battery_pct, 1), "flight_state": nav.state.name.lower(),
            "altitude_ekf_m": _f(ekf_z), "altimeter_m": _f(alt_m),
            "navdata_altitude_m": _f(nav.altitude_m),
            "roll_deg": _f(math.degrees(nav.roll_rad), 1),
            "pitch_deg": _f(math.degrees(nav.pitch_rad), 1),
            "yaw_deg": _f(math.degrees(nav.yaw_rad), 1),
            "speed_mps": _f(math.hypot(nav.vx_mps, nav.vy_mps), 2), "vz_mps": _f(nav.vz_mps, 2)}


class Producer:
    """``step()`` is the core (inline in tests); ``start()`` runs it at ``telemetry_hz``."""

    def __init__(self, session: Session, hub: Hub, config: StationConfig) -> None:
        self.session, self.hub, self.cfg = session, hub, config
        self._due: dict[str, float] = {}
        self._sent: dict[str, object] = {}
        self._rate_ref: tuple[int, dict[str, int]] | None = None
        self._rates: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.step_ms: list[float] = []

    def _every(self, kind: str, hz: float, now: float) -> bool:
        if now < self._due.get(kind, 0.0):
            return False
        self._due[kind] = now + 1.0 / hz
        return True

    def _put(self, kind: str, body: dict) -> None:
        self.hub.put(kind, json.dumps({"type": kind, **body}, separators=(",", ":")))

    def step(self, now: float | None = None) -> None:
        t0 = time.perf_counter()
        now = t0 if now is None else now
        tap = self.session.tap
        if self._every("telemetry", self.cfg.telemetry_hz, now):
            self._put("telemetry", self.telemetry(tap))
        if tap.log_version != self._sent.get("log"):
            self._sent["log"] = tap.log_version
            self._put("log", {"entries": list(tap.log)})  # list(): one C call under the GIL
        if self._every("camera", self.cfg.camera_hz, now):
            self._camera(tap)
        if self._every("map", self.cfg.map_hz, now):
            self._map(tap)
        if self._every("cloud", self.cfg.cloud_hz, now):
            self._cloud(tap)
        self.step_ms.append((time.perf_counter() - t0) * 1e3)
        del self.step_ms[:-1000]

    def _rates_hz(self, bus: Bus) -> dict[str, float]:
        now, counts = bus.clock.now_ns(), bus.counts()
        ref = self._rate_ref
        if ref is None or now < ref[0]:
            self._rate_ref = (now, counts)
        elif now - ref[0] >= 1_000_000_000:
            dt = (now - ref[0]) * 1e-9
            self._rates = {t: round((counts[t] - ref[1].get(t, 0)) / dt, 1) for t in RATE_TOPICS}
            self._rate_ref = (now, counts)
        return self._rates

    def telemetry(self, tap: StationTap) -> dict:
        lt = tap.latest
        nav, alt, pose = lt["/drone/navdata"].msg, lt["/drone/altimeter"].msg, lt["/ekf/pose"].msg
        status, img = lt["/slam/status"].msg, lt["/drone/image"]
        ekf_z = pose.position[2] if pose is not None else None
        latency = None if img.msg is None else (img.received_ns - img.msg.header.stamp_ns) * 1e-9
        slam = {} if status is None else {"quality": status.quality.value,
                                          "state": status.state.value,
                                          "tracked": status.tracked, "map_id": status.map_id}
        cloud = lt["/slam/map"].msg or lt["/slam/points"].msg
        slam["map_points"] = None if cloud is None else len(cloud.points)
        return {"mode": self.session.mode, "state": tap.state.value, "phase": tap.phase.value,
                "took_off": tap.took_off, "started": tap.started,
                "drone": drone_panel(nav, alt.range_m if alt is not None else None, ekf_z),
                "link": {"navdata_age_s": _f(lt["/drone/navdata"].age_s()),
                         "image_latency_s": _f(latency), "rates_hz": self._rates_hz(tap.bus)},
                "slam": slam, **self.session.extras()}

    def _camera(self, tap: StationTap) -> None:
        frame = self.session.camera_frame()
        if frame is None or frame[1] == self._sent.get("camera"):
            return
        jpeg, stamp = frame
        self._sent["camera"] = stamp
        feats, source = self._features(tap, stamp)
        self._put("camera", {"stamp_ns": stamp, "w": self.session.camera.width,
                             "h": self.session.camera.height,
                             "jpeg": base64.b64encode(jpeg).decode("ascii"),
                             "features": pl.rounded(feats, 1), "features_at": source})

    def _features(self, tap: StationTap, stamp: int) -> tuple[np.ndarray, str]:
        """Map points drawn on the frame: the SLAM map at the tracked pose of this frame
        (live), else -- a replay: ``/slam/map`` is not recorded -- the metric map-frame
        points at the recorded EKF pose nearest the frame's capture stamp (at most
        ``feature_pose_age_s`` away; the frame arrives ~0.1 s after its capture)."""
        lt, cam, n = tap.latest, self.session.camera, self.cfg.max_features
        sp, sm = lt["/slam/pose"].msg, lt["/slam/map"].msg
        if sp is not None and sm is not None and sp.header.stamp_ns == stamp:
            return pl.project_map_points(sm.points, T_from_pose(sp), cam, n), "tracked pose"
        pts, poses = lt["/slam/points"].msg, list(tap.recent_poses)
        pose = min(poses, key=lambda q: abs(q.header.stamp_ns - stamp)) if poses else None
        if sm is None and pts is not None and pose is not None and abs(
                pose.header.stamp_ns - stamp) <= self.cfg.feature_pose_age_s * 1e9:
            return pl.project_map_points(pts.points, pl.camera_T_from_body_pose(pose), cam,
                                         n), "EKF pose"
        return np.zeros((0, 2)), ""

    def _map(self, tap: StationTap) -> None:
        lt = tap.latest
        grid, visited, pose = lt["/map/occupancy"].msg, lt["/map/visited"].msg, lt["/ekf/pose"].msg
        target = lt["/planner/target"].msg
        key = (id(grid), id(visited), id(pose), len(tap.not_explorable))
        if key == self._sent.get("map"):
            return
        self._sent["map"] = key
        body: dict[str, Any] = {"grid": None, "pose": None, "target": None,
                                "path": pl.rounded(np.array(list(tap.trajectory))[:, :2])
                                if tap.trajectory else [],
                                "not_explorable": [list(p) for p in list(tap.not_explorable)]}
        if grid is not None:
            body["grid"] = {"png": pl.png_b64(pl.grid_rgba(grid, visited)), "w": grid.width,
                            "h": grid.height, "res": grid.resolution_m,
                            "origin": list(grid.origin_xy), "free_m2": pl.free_area_m2(grid),
                            "known": pl.known_bounds(grid),
                            "visited": 0 if visited is None else len(visited.cells)}
        if pose is not None:
            body["pose"] = [*pose.position[:2], pl.yaw_from_quat(pose.orientation)]
        if target is not None:
            body["target"] = [*target.position[:2], pl.yaw_from_quat(target.orientation)]
        self._put("map", body)

    def _cloud(self, tap: StationTap) -> None:
        pts = tap.latest["/slam/points"].msg
        key = (id(pts), len(tap.trajectory))
        if key == self._sent.get("cloud"):
            return
        self._sent["cloud"] = key
        xyz = pl.subsample(pts.points, self.cfg.max_cloud_points) if pts is not None else []
        self._put("cloud", {"points": pl.rounded(xyz) if len(xyz) else [],
                            "trajectory": pl.rounded(np.array(list(tap.trajectory)))
                            if tap.trajectory else []})

    # --- harness ------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="station-producer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / max(self.cfg.telemetry_hz, self.cfg.camera_hz)
        while not self._stop.wait(period):
            self.session.advance()
            self.step()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
