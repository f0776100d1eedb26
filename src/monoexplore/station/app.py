"""``run_station(...)``: the library function behind ``monoexplore station``.

:class:`StationApp` wires a session (live or replay), the producer thread, the hub and the
server, with the asyncio loop in its own thread so that tests (and the CLI's main thread,
which only waits for Ctrl-C) drive it the same way.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from monoexplore.errors import MonoexploreError
from monoexplore.station.config import StationConfig
from monoexplore.station.hub import Hub, new_token
from monoexplore.station.producer import Producer
from monoexplore.station.server import StationServer

if TYPE_CHECKING:
    from monoexplore.mission.config import MissionConfig


class StationApp:
    def __init__(self, session: Any, config: StationConfig | None = None,
                 token: str | None = None) -> None:
        self.session, self.cfg = session, config or StationConfig()
        self.token = token or new_token()
        self.hub = Hub()
        self.producer = Producer(session, self.hub, self.cfg)
        self.server = StationServer(session, self.hub, self.token, self.cfg)
        self.loop = asyncio.new_event_loop()
        self._thread: threading.Thread | None = None
        self.port: int | None = None

    @property
    def url(self) -> str:
        return f"http://{self.cfg.host}:{self.port}/?token={self.token}"

    @property
    def viewer_url(self) -> str:
        return f"http://{self.cfg.host}:{self.port}/"

    def start(self) -> StationApp:
        ready = threading.Event()
        errors: list[BaseException] = []

        def run() -> None:
            asyncio.set_event_loop(self.loop)
            try:
                self.port = self.loop.run_until_complete(self.server.start())
            except BaseException as exc:  # e.g. the port is taken
                errors.append(exc)
                ready.set()
                return
            ready.set()
            self.loop.run_forever()

        self._thread = threading.Thread(target=run, name="station-asyncio", daemon=True)
        self._thread.start()
        ready.wait(10.0)
        if errors:
            raise MonoexploreError(f"station: cannot listen on {self.cfg.host}:{self.cfg.port}: "
                                   f"{errors[0]}")
        if hasattr(self.session, "start"):
            self.session.start()
        self.producer.start()
        return self

    def stop(self, land: bool = True) -> None:
        """Land (live, through the command path), stop the threads, finish the recording."""
        if land:
            self.session.land_and_stop()
        self.producer.stop()
        self.session.close()
        if self._thread is not None and self._thread.is_alive():
            fut = asyncio.run_coroutine_threadsafe(self._shutdown(), self.loop)
            try:
                with contextlib.suppress(TimeoutError, concurrent.futures.TimeoutError):
                    fut.result(6.0)
            finally:
                self.loop.call_soon_threadsafe(self.loop.stop)
                self._thread.join(5.0)

    async def _shutdown(self) -> None:
        """Close the server (a client that never reads cannot finish its closing handshake:
        at most 3 s for it), then cancel and collect every task still on the loop, so that
        none is destroyed pending when the loop stops."""
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self.server.stop(), 3.0)
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in rest:
            t.cancel()
        await asyncio.gather(*rest, return_exceptions=True)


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
