"""Clients of the ground station for load tests (issue 14 item 5): a client that completes
the WebSocket handshake and never reads, viewers that connect, read, try to command with a
wrong or no token and drop in a loop, and the operator's one command with the session token
(what the browser's buttons send). Used by ``tests/test_station_unit.py`` and by
``monoexplore bench station-load`` (:mod:`monoexplore.bench.station_load`)."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
from collections import Counter
from typing import Any

WRONG_TOKEN = "wrong-token"
#: the operator's source address: no viewer (all from 127.0.0.1) can ever share it, even when
#: the thousands of viewer connections reuse the operator's closed ephemeral port (Linux
#: routes all of 127.0.0.0/8 to the loopback)
OPERATOR_SOURCE = "127.0.0.2"
#: a viewer the station turned away (503, too many new sessions) tries again this much later,
#: as the page does after a closed connection (station.js: ``setTimeout(connect, 1000)``)
RETRY_S = 1.0


def stalled_client(port: int, host: str = "127.0.0.1") -> socket.socket:
    """Completes the WebSocket handshake, then never reads a byte (tiny receive buffer)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect((host, port))
    s.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
              b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    return s


def churning_viewers(port: int, n: int, stop: Any, tries: list[str],
                     host: str = "127.0.0.1", pause_s: float = 0.0) -> None:
    """``n`` viewers in a loop: connect (no token, or a wrong one), read the hello and a few
    payloads, try to command (a ``takeoff`` with a wrong token), drop the connection; again
    (after ``pause_s``; 0: at once, as fast as they can) until ``stop`` (a
    ``threading.Event`` or a ``multiprocessing`` one) is set. Each session appends the role
    the server gave it to ``tries`` (``error: ...`` if it failed; one turned away by the
    station's session limit tries again after :data:`RETRY_S`, as the page does)."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    def viewer(k: int) -> None:
        j = 0
        while not stop.is_set():
            j += 1
            q = "" if (k + j) % 2 else f"?token={WRONG_TOKEN}"
            try:
                with connect(f"ws://{host}:{port}/ws{q}", open_timeout=5,
                             close_timeout=1, proxy=None) as ws:
                    hello = json.loads(ws.recv(timeout=5))
                    tries.append(hello["role"])
                    for _ in range(3):
                        ws.recv(timeout=5)
                    ws.send(json.dumps({"type": "command", "command": "takeoff",
                                        "token": WRONG_TOKEN}))
            except InvalidStatus as exc:  # turned away (503): again after 1 s, as the page does
                tries.append(f"error: {type(exc).__name__} {exc.response.status_code}")
                stop.wait(RETRY_S)
            except Exception as exc:  # a refused or timed-out connection counts as such
                tries.append(f"error: {type(exc).__name__}")
            if pause_s > 0:
                stop.wait(pause_s)

    threads = [threading.Thread(target=viewer, args=(k,), daemon=True) for k in range(n)]
    for t in threads:
        t.start()
    stop.wait()
    for t in threads:
        t.join(10)


def viewers_process(port: int, n: int, stop: Any, results: Any, pause_s: float = 0.0) -> None:
    """:func:`churning_viewers` in a process of its own (as browsers are), until ``stop``;
    then puts ``{"tries": {role or error: sessions}, "cpu_s": this process's CPU}`` on the
    ``results`` queue. The process runs at the lowest CPU priority (``nice 19``, and on Linux
    ``SCHED_IDLE``: it runs only on a core nothing else wants, and a waking mission thread
    preempts it at once -- at nice 19 alone it still took 60 s of CPU in a 146 s run on the
    2 cores, and every wake-up of the mission's threads could wait behind it): viewers are
    browsers on other machines, and on a 2-core bench machine their own CPU would otherwise
    be charged to the mission's tick times; what the mission pays for them (the server's
    sockets, handshakes, payloads and the refused commands) stays in its own process."""
    import os
    import resource

    with contextlib.suppress(OSError, AttributeError):
        os.nice(19)
    with contextlib.suppress(OSError, AttributeError):  # Linux: below every nice level, and
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))  # preempted at once
    tries: list[str] = []
    churning_viewers(port, n, stop, tries, pause_s=pause_s)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    results.put({"tries": dict(Counter(tries)), "cpu_s": round(ru.ru_utime + ru.ru_stime, 2)})


def operator_command(port: int, token: str, command: str, timeout_s: float = 30.0,
                     host: str = "127.0.0.1",
                     source: str | None = OPERATOR_SOURCE) -> tuple[dict, str]:
    """Connect with the session token (as the operator's browser; from ``source``, None: any
    address), send ``command`` and wait for the server's reply; the reply and this client's
    address (``host:port``, as the server logs it with the request)."""
    from websockets.sync.client import connect

    where = {} if source is None else {"source_address": (source, 0)}
    with connect(f"ws://{host}:{port}/ws?token={token}", open_timeout=timeout_s,
                 close_timeout=1, max_size=None, proxy=None, **where) as ws:
        local = "{}:{}".format(*ws.socket.getsockname()[:2])
        hello = json.loads(ws.recv(timeout=timeout_s))
        if hello.get("role") != "operator":
            raise RuntimeError(f"the session token gave the role {hello.get('role')!r}")
        ws.send(json.dumps({"type": "command", "command": command}))
        while True:
            msg = json.loads(ws.recv(timeout=timeout_s))
            if msg.get("type") == "reply":
                return msg, local
