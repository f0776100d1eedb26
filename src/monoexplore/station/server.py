"""The web server: static page + one WebSocket per browser, on one port (``websockets``).

Each connection gets a role from the token in its URL (``operator`` with the session token,
``viewer`` without). Its sender task sends, every ``send_period_s``, whatever the hub holds
that is newer than what this client already got (latest wins); a client that reads nothing
stalls only its own sender, inside the websocket's bounded write buffer. Commands from a
viewer are refused with a visible message and still logged (``/ground/command``).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import mimetypes
import time
from importlib import resources
from typing import Any, Protocol
from urllib.parse import parse_qs, urlparse

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from monoexplore.mission.commands import CommandRequest, CommandSource, OperatorCommand
from monoexplore.station.config import StationConfig
from monoexplore.station.hub import Hub, token_ok

log = logging.getLogger(__name__)
STATIC_FILES = ("index.html", "station.js", "station.css")
NO_TOKEN = "refused: no valid session token (read-only viewer)"
BUSY = "station busy: too many new viewer sessions a second, retry later\n"
_REASONS = {200: "OK", 404: "Not Found", 503: "Service Unavailable"}


class TokenBucket:
    """At most ``rate`` a second on average, bursts of one second's worth (at least 1);
    ``start`` tokens at first (default: a full bucket)."""

    def __init__(self, rate: float, start: float | None = None) -> None:
        self.rate, self.t = rate, time.monotonic()
        self.budget = max(rate, 1.0) if start is None else start

    def take(self) -> bool:
        now = time.monotonic()
        self.budget = min(max(self.rate, 1.0), self.budget + (now - self.t) * self.rate)
        self.t = now
        if self.budget >= 1.0:
            self.budget -= 1.0
            return True
        return False


class CommandSink(Protocol):
    mode: str

    def submit(self, req: CommandRequest) -> str | None: ...


def static_asset(name: str) -> bytes | None:
    """A file shipped in ``monoexplore/station/static`` (package data), or None."""
    if name not in STATIC_FILES:
        return None
    return resources.files("monoexplore.station").joinpath("static", name).read_bytes()


def http_response(status: int, body: bytes, content_type: str) -> Response:
    headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                       ("Cache-Control", "no-store"), ("X-Content-Type-Options", "nosniff")])
    return Response(status, _REASONS[status], headers, body)


def role_for(path: str, token: str) -> str:
    given = parse_qs(urlparse(path).query).get("token", [""])[0]
    return "operator" if token_ok(given, token) else "viewer"


def parse_command(msg: dict[str, Any]) -> OperatorCommand | None:
    with contextlib.suppress(ValueError, TypeError):
        return OperatorCommand(msg.get("command"))
    return None


class StationServer:
    def __init__(self, session: Any, hub: Hub, token: str, config: StationConfig) -> None:
        self.session, self.hub, self.token, self.cfg = session, hub, token, config
        self.clients: set[ServerConnection] = set()
        self.server: Server | None = None
        self.refused_unlogged = 0  # refused at the server, over the log rate (all time)
        self._unlogged_since = 0  # ... since the last one handed to the mission
        self._refusals = TokenBucket(config.refused_log_per_s, start=1.0)
        # (issue 14) new viewer sessions a second: a reconnect storm is turned away before its
        # handshake (503), so it cannot take the CPU the drone's loop needs; operators (the
        # session token) are always let in
        self._viewer_sessions = TokenBucket(config.viewer_sessions_per_s)
        self.viewers_turned_away = 0

    def process_request(self, conn: ServerConnection, request: Request) -> Response | None:
        path = urlparse(request.path).path
        if path == "/ws":
            if role_for(request.path, self.token) == "operator" or self._viewer_sessions.take():
                return None  # the WebSocket handshake
            self.viewers_turned_away += 1
            return http_response(503, BUSY.encode(), "text/plain; charset=utf-8")
        name = "index.html" if path == "/" else path.lstrip("/")
        body = static_asset(name)
        if body is None:
            return http_response(404, b"not found\n", "text/plain; charset=utf-8")
        ctype = mimetypes.guess_type(name)[0] or "application/octet-stream"
        return http_response(200, body, f"{ctype}; charset=utf-8")

    async def start(self) -> int:
        self.server = await serve(self.handler, self.cfg.host, self.cfg.port,
                                  process_request=self.process_request,
                                  write_limit=self.cfg.write_limit_bytes,
                                  max_size=2**16, compression=None, close_timeout=1.0)
        return self.server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()

    async def handler(self, ws: ServerConnection) -> None:
        role = role_for(ws.request.path if ws.request else "", self.token)
        self.clients.add(ws)
        sender = asyncio.create_task(self._send_loop(ws))
        try:
            await ws.send(json.dumps({"type": "hello", "role": role,
                                      "mode": self.session.mode}))
            async for raw in ws:
                reply = self.on_message(raw, role, _peer(ws))
                if reply is not None:
                    await ws.send(json.dumps(reply))
        except ConnectionClosed:
            pass
        finally:
            sender.cancel()
            self.clients.discard(ws)

    async def _send_loop(self, ws: ServerConnection) -> None:
        cursor: dict[str, int] = {}
        with contextlib.suppress(ConnectionClosed):
            while True:
                for _, payload in self.hub.since(cursor):
                    await ws.send(payload)  # waits only for THIS client's buffer
                await asyncio.sleep(self.cfg.send_period_s)

    def on_message(self, raw: str | bytes, role: str, peer: str) -> dict | None:
        """A client's request -> the reply to that client (commands, replay controls)."""
        try:
            msg = json.loads(raw)
            kind = msg.get("type")
        except (ValueError, AttributeError):
            return {"type": "reply", "ok": False, "text": "malformed message (JSON expected)"}
        if kind == "command":
            return self.on_command(msg, role, peer)
        if kind in ("seek", "play") and self.session.mode == "replay":
            if kind == "seek":
                self.session.seek(float(msg.get("t_s", 0.0)))
            else:
                self.session.set_playing(bool(msg.get("playing")), msg.get("speed"))
            return None
        return {"type": "reply", "ok": False, "text": f"unknown request type {kind!r}"}

    def on_command(self, msg: dict[str, Any], role: str, peer: str) -> dict:
        cmd = parse_command(msg)
        if cmd is None:
            return {"type": "reply", "ok": False,
                    "text": f"unknown command {msg.get('command')!r}"}
        authorised = role == "operator" or token_ok(msg.get("token"), self.token)
        if not authorised and not self._may_log_refusal():  # refused here, counted
            self.refused_unlogged += 1
            self._unlogged_since += 1
            return {"type": "reply", "ok": False, "command": cmd.value, "text": NO_TOKEN}
        reason = "" if authorised else NO_TOKEN
        if not authorised and self._unlogged_since:
            reason += f" (+{self._unlogged_since} more refused by the station, not logged)"
            self._unlogged_since = 0
        req = CommandRequest(cmd, CommandSource.STATION, authorised, peer, reason)
        refused = self.session.submit(req)  # logged in the recording either way (live)
        if not authorised:
            return {"type": "reply", "ok": False, "command": cmd.value, "text": NO_TOKEN}
        if refused:
            return {"type": "reply", "ok": False, "command": cmd.value, "text": refused}
        return {"type": "reply", "ok": True, "command": cmd.value, "text": f"{cmd.value} sent"}


    def _may_log_refusal(self) -> bool:
        """A token bucket of ``refused_log_per_s`` (burst 1 second's worth)."""
        return self._refusals.take()


def _peer(ws: ServerConnection) -> str:
    with contextlib.suppress(Exception):
        host, port = ws.remote_address[:2]
        return f"{host}:{port}"
    return "?"
