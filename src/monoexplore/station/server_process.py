"""The station's web server in a process of its own (issue 14 item 5).

Every WebSocket handshake, every viewer's message and every send runs Python code; in the
mission's process that code takes the interpreter lock from the mission's loop (20 viewers in
a reconnect loop, ~650 sessions a second, lengthened the real mission's median tick by 6-10
ms: docs/station.md). So the server -- :class:`~monoexplore.station.server.StationServer`,
unchanged, with its own :class:`~monoexplore.station.hub.Hub` -- runs in a child process
started with ``spawn`` (no inherited threads or locks), at a lower CPU priority
(``station.server_nice``: the drone's loop first on a shared machine). One duplex pipe joins
the two:

- parent -> child: ``("put", kind, payload)`` (the producer's payloads, latest wins in the
  child's hub), ``("reply", rid, result)``, ``("stats", rid)``, ``("stop",)``;
- child -> parent: ``("ready", port)`` or ``("error", text)`` once, then ``("submit", rid,
  CommandRequest)`` (``rid`` None: no answer wanted, a refused viewer's command), ``("seek",
  t_s)``, ``("play", playing, speed)``, ``("stats", rid, dict)``.

The parent's side (:class:`ServerProcess`) hands requests to the session's ``submit`` from
its own reader thread: ``LiveSession.submit`` only queues, the mission thread drains the
queue between ticks, so the mission never waits on the server, and the server never waits on
the mission except for an operator's command (its reply names the refusal, if any). If the
parent goes away the child's pipe closes and it exits; if the child dies the mission flies on
without a station (logged).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import multiprocessing as mp
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

from monoexplore.errors import MonoexploreError
from monoexplore.mission.commands import CommandRequest
from monoexplore.station.config import StationConfig
from monoexplore.station.hub import Hub

log = logging.getLogger(__name__)
NO_ANSWER = "station: the mission did not answer the command in time"


class _Pipe:
    """A connection end shared by threads (``Connection.send`` is not thread-safe)."""

    def __init__(self, conn: Any) -> None:
        self.conn, self._lock = conn, threading.Lock()

    def send(self, msg: tuple) -> bool:
        with self._lock:
            try:
                self.conn.send(msg)
                return True
            except (OSError, EOFError, ValueError):  # the other side is gone
                return False


def _messages(conn: Any) -> Iterator[tuple]:
    """What arrives on a pipe end, until the other side closes it."""
    while True:
        try:
            yield conn.recv()
        except (EOFError, OSError):
            return


class _Answers:
    """Request ids and the threads waiting for their answers."""

    def __init__(self) -> None:
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._waiting: dict[int, tuple[threading.Event, list]] = {}

    def open(self) -> tuple[int, threading.Event, list]:
        rid, ev, box = next(self._ids), threading.Event(), []
        with self._lock:
            self._waiting[rid] = (ev, box)
        return rid, ev, box

    def answer(self, rid: int, value: object) -> None:
        with self._lock:
            item = self._waiting.pop(rid, None)
        if item is not None:
            item[1].append(value)
            item[0].set()

    def close(self, rid: int) -> None:
        with self._lock:
            self._waiting.pop(rid, None)

    def ask(self, pipe: _Pipe, kind: str, args: tuple, timeout_s: float,
            default: object = None) -> object:
        """Send ``(kind, rid, *args)`` and wait for its answer; ``default`` if the message
        cannot go, or no answer comes within ``timeout_s``."""
        rid, ev, box = self.open()
        if not pipe.send((kind, rid, *args)) or not ev.wait(timeout_s) or not box:
            self.close(rid)
            return default
        return box[0]

    def fail_all(self) -> None:
        with self._lock:
            items, self._waiting = list(self._waiting.values()), {}
        for ev, _ in items:
            ev.set()


class _RemoteSession:
    """What the server sees of the session, in the child: its mode, and requests forwarded."""

    def __init__(self, mode: str, pipe: _Pipe, answers: _Answers, timeout_s: float) -> None:
        self.mode, self.pipe, self.answers, self.timeout_s = mode, pipe, answers, timeout_s

    def submit(self, req: CommandRequest) -> str | None:
        if not req.authorised:  # refused anyway: logged by the mission, no answer needed
            self.pipe.send(("submit", None, req))
            return None
        return self.answers.ask(self.pipe, "submit", (req,), self.timeout_s,  # type: ignore[return-value]
                                NO_ANSWER)

    def seek(self, t_s: float) -> None:
        self.pipe.send(("seek", float(t_s)))

    def set_playing(self, playing: bool, speed: object = None) -> None:
        self.pipe.send(("play", bool(playing), speed))


def _server_stats(server: Any) -> dict[str, Any]:
    conns = list(server.clients)
    buffered = [c.transport.get_write_buffer_size() for c in conns if c.transport is not None]
    return {"pid": os.getpid(), "connections": len(conns),
            "max_buffered_bytes": max(buffered, default=0),
            "refused_unlogged": server.refused_unlogged,
            "viewers_turned_away": server.viewers_turned_away,
            "hub_bytes": server.hub.nbytes()}


def child_main(conn: Any, token: str, config: StationConfig, mode: str) -> None:
    """The child process: serve until told to stop or until the parent's pipe closes."""
    from monoexplore.station.server import StationServer

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it lands first
    with contextlib.suppress(OSError):
        os.nice(config.server_nice)
    pipe, answers, hub = _Pipe(conn), _Answers(), Hub()
    session = _RemoteSession(mode, pipe, answers, config.command_timeout_s)
    server = StationServer(session, hub, token, config)
    loop = asyncio.new_event_loop()
    asyncio.set_event_loop(loop)
    try:
        port = loop.run_until_complete(server.start())
    except BaseException as exc:  # e.g. the port is taken
        pipe.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    pipe.send(("ready", port))
    done = asyncio.Event()

    def reader() -> None:
        for msg in _messages(conn):
            kind = msg[0]
            if kind == "put":
                hub.put(msg[1], msg[2])
            elif kind == "reply":
                answers.answer(msg[1], msg[2])
            elif kind == "stats":
                fut = asyncio.run_coroutine_threadsafe(_stats_async(server), loop)
                with contextlib.suppress(Exception):
                    pipe.send(("stats", msg[1], fut.result(5.0)))
            elif kind == "stop":
                break
        answers.fail_all()
        loop.call_soon_threadsafe(done.set)

    threading.Thread(target=reader, name="station-pipe", daemon=True).start()
    loop.run_until_complete(_serve_until(server, done))
    loop.close()


async def _stats_async(server: Any) -> dict[str, Any]:
    return _server_stats(server)


async def _serve_until(server: Any, done: asyncio.Event) -> None:
    """Serve until ``done``; then close the server (a client that never reads cannot finish
    its closing handshake: at most 3 s for it) and collect every task left on the loop."""
    await done.wait()
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(server.stop(), 3.0)
    rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
    for t in rest:
        t.cancel()
    await asyncio.gather(*rest, return_exceptions=True)


class ForwardingHub(Hub):
    """The parent's hub: keeps the latest payload per kind (for ``latest``/``nbytes``) and
    forwards each one to the server process."""

    def __init__(self, pipe: _Pipe | None = None) -> None:
        super().__init__()
        self.pipe = pipe

    def put(self, kind: str, payload: str) -> None:
        super().put(kind, payload)
        if self.pipe is not None:
            self.pipe.send(("put", kind, payload))


class ServerProcess:
    """The parent's handle on the server process."""

    def __init__(self, session: Any, token: str, config: StationConfig) -> None:
        self.session, self.token, self.cfg = session, token, config
        self.port: int | None = None
        self.process: Any = None
        self.pipe: _Pipe | None = None
        self._stats = _Answers()
        self._reader: threading.Thread | None = None

    def start(self, timeout_s: float = 60.0) -> int:
        ctx = mp.get_context("spawn")
        parent_conn, child_conn = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=child_main, name="monoexplore-station-server",
                                   args=(child_conn, self.token, self.cfg, self.session.mode),
                                   daemon=True)
        self.process.start()
        child_conn.close()
        if not parent_conn.poll(timeout_s):
            self.process.kill()
            raise MonoexploreError("station: the server process did not start "
                                   f"within {timeout_s:g} s")
        try:
            first = parent_conn.recv()
        except EOFError:
            raise MonoexploreError("station: the server process exited while starting "
                                   f"(exit code {self.process.exitcode})") from None
        if first[0] == "error":
            self.process.join(5.0)
            raise MonoexploreError(f"station: cannot listen on {self.cfg.host}:"
                                   f"{self.cfg.port}: {first[1]}")
        self.port = int(first[1])
        self.pipe = _Pipe(parent_conn)
        self._reader = threading.Thread(target=self._read, name="station-server-pipe",
                                        daemon=True)
        self._reader.start()
        return self.port

    def _read(self) -> None:
        for msg in _messages(self.pipe.conn):  # type: ignore[union-attr]
            kind = msg[0]
            try:
                if kind == "submit":
                    result = self.session.submit(msg[2])
                    if msg[1] is not None:
                        self.pipe.send(("reply", msg[1], result))  # type: ignore[union-attr]
                elif kind == "seek":
                    self.session.seek(msg[1])
                elif kind == "play":
                    self.session.set_playing(msg[1], msg[2])
                elif kind == "stats":
                    self._stats.answer(msg[1], msg[2])
            except Exception as exc:  # a session that refuses a request must not end this
                log.warning("station: request %r failed: %s", kind, exc)
        self._stats.fail_all()
        if self.process is not None and self.process.exitcode not in (None, 0):
            log.warning("station: the server process ended (exit code %s); the mission "
                        "flies on without a station", self.process.exitcode)

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.is_alive()

    def stats(self, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """The server's connections and buffers (None if it does not answer)."""
        if self.pipe is None or not self.alive:
            return None
        return self._stats.ask(self.pipe, "stats", (), timeout_s)  # type: ignore[return-value]

    def stop(self, timeout_s: float = 8.0) -> None:
        if self.process is None:
            return
        if self.pipe is not None:
            self.pipe.send(("stop",))
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(2.0)
        if self.pipe is not None:
            with contextlib.suppress(OSError):
                self.pipe.conn.close()
        if self._reader is not None:
            self._reader.join(2.0)
