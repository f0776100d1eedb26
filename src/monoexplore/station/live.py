"""A live session: the simulated drone and the whole autonomy stack idle on the ground
(``Mission(..., auto_start=False)``), ticked in its own thread paced to wall-clock time, with
every logged topic recorded. Operator commands arrive through a non-blocking queue and are
published on ``/ground/command`` by the mission thread itself, between two ticks."""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from monoexplore.bus import McapRecorder
from monoexplore.errors import MonoexploreError
from monoexplore.eval.report import atomic_write
from monoexplore.messages import CmdVel, Event, Header
from monoexplore.mission.commands import CommandRequest, CommandSource, OperatorCommand
from monoexplore.mission.config import MissionConfig, mission_config_yaml
from monoexplore.mission.runner import Mission
from monoexplore.mission.state_machine import MissionState
from monoexplore.station import payloads as pl
from monoexplore.station.config import StationConfig
from monoexplore.station.tap import StationTap
from monoexplore.station.topics import PROBE, PROBE_EVENT, RecordingView

log = logging.getLogger(__name__)
_MS = 1_000_000


def pace_sleep_s(sim_s: float, wall_s: float, realtime_factor: float) -> float:
    """How long to wait so that simulated time does not run ahead of wall time x factor."""
    return max(0.0, sim_s / realtime_factor - wall_s)


class LiveSession:
    mode = "live"

    def __init__(self, room: object, seed: int, out_dir: str | Path,
                 config: StationConfig | None = None,
                 mission_config: MissionConfig | None = None, drone: str = "sim",
                 backend_options: dict[str, object] | None = None) -> None:
        from monoexplore.backends import parse_drone_spec
        from monoexplore.world import load_room
        from monoexplore.world.room import Room

        self.cfg = config or StationConfig()
        self.room = room if isinstance(room, Room) else load_room(room)
        self.out = Path(out_dir)
        self.recording = self.out / "run.mcap"
        self.mcfg = mission_config or MissionConfig()
        self._config_yaml = mission_config_yaml(self.mcfg)
        self.seed = seed
        parse_drone_spec(drone)  # an unknown backend is refused before anything starts
        self.drone_spec = drone
        self.backend_options = dict(backend_options or {})  # a hardware drone's ports, camera
        self._meta = {"room": self.room.name, "seed": str(seed), "strategy":
                      self.mcfg.explore.strategy.value, "station": "live",
                      "config_yaml": self._config_yaml}
        self._cmds: queue.SimpleQueue[CommandRequest] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._rec: McapRecorder | None = None
        self.tick_ms: deque[float] = deque(maxlen=2000)  # wall cost of each mission tick
        self.failure: str | None = None
        self._probe: dict[str, Any] = {}
        self._probe_ns = -(10**18)
        self._probe_seq = 0

    # --- commands (any thread; never blocks) ------------------------------------------------
    def submit(self, req: CommandRequest) -> str | None:
        """Queue a command for the mission thread; None = queued (the answer is logged)."""
        self._cmds.put(req)
        return None

    def _drain_commands(self) -> None:
        while True:
            try:
                r = self._cmds.get_nowait()
            except queue.Empty:
                return
            self.mission.comm.request(r.command, r.source, authorised=r.authorised,
                                      client=r.client, reason=r.reason)

    # --- the mission thread ---------------------------------------------------------------
    def prepare(self) -> None:
        """The run folder and its ``config.yaml`` (like an explore run): written when the
        session starts, after the station is listening, so that a refused start (a port in
        use) leaves nothing behind."""
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MonoexploreError(f"station: cannot create {self.out} "
                                   f"({exc.strerror or exc})") from None
        atomic_write(self.out / "config.yaml", self._config_yaml)

    def start(self, timeout_s: float = 120.0) -> None:
        """Build the drone and the stack IN the mission thread (the renderer's EGL context
        belongs to the thread that created it), start recording, then tick."""
        self.prepare()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="station-mission", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s) or self.failure is not None:
            self._stop.set()
            raise MonoexploreError(f"station: the simulated drone did not start: "
                                   f"{self.failure or 'timeout'}")

    def _build(self) -> None:
        from monoexplore.backends import open_backend

        self.backend = open_backend(self.drone_spec, self.room, self.seed,
                                    **self.backend_options)
        self.drone = self.backend.drone
        self.mission = Mission(self.drone, self.mcfg, auto_start=False,
                               fault_hooks=self.backend.fault_hooks,
                               capabilities=self.backend.capabilities)
        self.bus = self.mission.bus
        self.tap = StationTap(self.bus, self.cfg)
        self.camera = self.drone.camera
        self._rec = McapRecorder(self.recording, RecordingView(self.bus),  # type: ignore[arg-type]
                                 self.mcfg.recorder, metadata=self._meta)
        self._rec.start()
        info = yaml.safe_dump(self.drone.camera.to_camera_info(), sort_keys=False)
        self._rec.add_attachment("camera_info.yaml", info.encode(), "application/yaml", 0)

    def _run(self) -> None:
        try:
            self._build()
        except Exception as exc:
            self.failure = f"{type(exc).__name__}: {exc}"
            self._ready.set()
            return
        self._ready.set()
        try:
            self._loop()
        finally:  # in this thread: the renderer's GL context lives here
            for part in (self.mission, self.drone):
                with contextlib.suppress(Exception):
                    part.close()

    def _loop(self) -> None:
        period = self.mcfg.mission.control_period_ms * _MS
        wall0, sim0 = time.perf_counter(), self.mission.now_ns
        try:
            while not self._stop.is_set():
                self._drain_commands()
                if self.mission.comm.sm.state is MissionState.LANDED:
                    time.sleep(0.05)  # the mission is over: keep serving, stop simulating
                    continue
                t0 = time.perf_counter()
                self.mission.tick()
                self.tick_ms.append((time.perf_counter() - t0) * 1e3)
                self._maybe_probe()
                sim_s = (self.mission.now_ns - sim0) * 1e-9
                wall_s = time.perf_counter() - wall0
                wait = pace_sleep_s(sim_s, wall_s, self.cfg.realtime_factor)
                if wait > 0:
                    time.sleep(wait)
                elif wall_s - sim_s / self.cfg.realtime_factor > 0.5:  # behind: never burst
                    wall0, sim0 = time.perf_counter(), self.mission.now_ns - period
        except Exception as exc:  # a bug must not leave it flying
            log.exception("mission thread failed")
            self.failure = f"{type(exc).__name__}: {exc}"
            with contextlib.suppress(Exception):
                self.drone.send(CmdVel())
                self.drone.land()

    def _maybe_probe(self) -> None:
        """Figures that are not on the bus, read in the mission thread (no locks taken)."""
        now = self.mission.now_ns
        if now - self._probe_ns < self.cfg.probe_period_s * 1e9:
            return
        self._probe_ns = now
        m = self.mission
        st = m.fusion.current(now)
        ticks = np.array(self.tick_ms) if self.tick_ms else np.zeros(1)
        self._probe = {
            "flight_time_s": round(m.comm.executive.flight_time_s(now), 1),
            "sim_time_s": round(now * 1e-9, 2),
            "keyframes": len(m.slam.map.keyframes),
            "scale": pl._finite(st.scale), "scale_accuracy": pl._finite(st.scale_accuracy),
            "scale_std": pl._finite(st.scale_std),
            "ekf_speed_mps": pl._finite(float(np.hypot(*st.velocity[:2]))),
            "tick_ms_p50": round(float(np.median(ticks)), 2),
            "tick_ms_max": round(float(ticks.max()), 2),
            "tracking_losses": m.comm.executive.tracking_losses,
            "recoveries": m.comm.executive.recoveries}
        self._record_probe(now)

    def _record_probe(self, now_ns: int) -> None:
        """The probe into the recording (``/station/probe``): replay shows these panels too."""
        if self._rec is None:
            return
        self._probe_seq += 1
        self._rec.record(PROBE, Event(Header(self._probe_seq, now_ns, "map"), PROBE_EVENT,
                                      dict(self._probe)), now_ns)

    def extras(self) -> dict[str, Any]:
        return {"probe": self._probe, "failure": self.failure, "recording": str(self.recording)}

    def camera_frame(self) -> tuple[bytes, int] | None:
        img = self.tap.latest["/drone/image"].msg
        if img is None:
            return None
        return pl.jpeg_bytes(img, self.cfg.jpeg_quality), img.header.stamp_ns

    def advance(self) -> None:
        pass

    # --- shutdown -------------------------------------------------------------------------
    def land_and_stop(self, timeout_s: float = 30.0) -> None:
        """Land through the same command path as the buttons (Ctrl-C), then finish the file."""
        comm = getattr(getattr(self, "mission", None), "comm", None)
        alive = self._thread is not None and self._thread.is_alive()
        if comm is not None and alive and comm.executive.took_off and (
                comm.sm.state is not MissionState.LANDED):
            self.submit(CommandRequest(OperatorCommand.LAND, CommandSource.CLI))
            t_end = time.perf_counter() + timeout_s
            while comm.sm.state is not MissionState.LANDED and time.perf_counter() < t_end:
                time.sleep(0.1)
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10.0)
        if self._rec is not None:
            self._rec.close()
            self._rec = None

