"""``run_station(...)``: the library function behind ``monoexplore station``.

:class:`StationApp` wires a session (live or replay), the producer thread, the hub and the
web server. The server runs in a process of its own (:mod:`~monoexplore.station.server_process`):
the producer's payloads go to it over a pipe, commands come back and reach the session's
``submit`` from a reader thread, so no viewer ever runs code in the mission's interpreter.
Tests (and the CLI's main thread, which only waits for Ctrl-C) drive it the same way.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from monoexplore.station.config import StationConfig
from monoexplore.station.hub import new_token
from monoexplore.station.producer import Producer
from monoexplore.station.server_process import ForwardingHub, ServerProcess

if TYPE_CHECKING:
    from monoexplore.mission.config import MissionConfig


class StationApp:
    def __init__(self, session: Any, config: StationConfig | None = None,
                 token: str | None = None) -> None:
        self.session, self.cfg = session, config or StationConfig()
        self.token = token or new_token()
        self.hub = ForwardingHub()
        self.producer = Producer(session, self.hub, self.cfg)
        self.server = ServerProcess(session, self.token, self.cfg)
        self.port: int | None = None

    @property
    def url(self) -> str:
        return f"http://{self.cfg.host}:{self.port}/?token={self.token}"

    @property
    def viewer_url(self) -> str:
        return f"http://{self.cfg.host}:{self.port}/"

    def start(self) -> StationApp:
        """Listen (a refused port raises before the session starts: nothing is written),
        then start the session and the producer."""
        self.port = self.server.start()
        self.hub.pipe = self.server.pipe
        if hasattr(self.session, "start"):
            self.session.start()
        self.producer.start()
        return self

    def server_stats(self) -> dict[str, Any] | None:
        """The server process's pid, connections, largest client send buffer, refusals it
        did not hand on, hub size (None if it does not answer)."""
        return self.server.stats()

    def stop(self, land: bool = True) -> None:
        """Land (live, through the command path), stop the threads, finish the recording,
        stop the server process."""
        try:
            if land:
                self.session.land_and_stop()
            self.producer.stop()
            self.session.close()
        finally:
            self.server.stop()


def run_station(room: str = "airlab", seed: int = 1, host: str = "127.0.0.1", port: int = 8765,
                out: str | Path | None = None, replay: str | Path | None = None,
                config: StationConfig | None = None,
                mission_config: MissionConfig | None = None, drone: str = "sim",
                backend_options: dict[str, object] | None = None) -> int:
    """Serve the ground station until Ctrl-C (then land and finish ``run.mcap``);
    ``mission_config`` (``--config FILE``) flies the live mission."""
    import dataclasses

    cfg = dataclasses.replace(config or StationConfig(), host=host, port=port)
    if replay is not None:
        from monoexplore.station.replay import ReplaySession

        session: Any = ReplaySession(replay, cfg)
    else:
        from monoexplore.station.live import LiveSession

        out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="station-"))
        session = LiveSession(room, seed, out_dir, cfg, mission_config, drone=drone,
                              backend_options=backend_options)
    app = StationApp(session, cfg).start()
    print(f"monoexplore station ({session.mode}): open {app.url}", flush=True)
    print(f"read-only viewers: {app.viewer_url}", flush=True)
    if replay is None:
        print(f"recording to {session.recording}", flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("station: landing and finishing the recording ...", file=sys.stderr, flush=True)
        app.stop(land=True)
        raise
