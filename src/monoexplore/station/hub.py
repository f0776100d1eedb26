"""Latest-wins payload slots between the producer and the browser clients.

The producer thread ``put``s one encoded payload per kind (telemetry, camera, map, ...); each
client's sender asks for what is newer than what it already sent (:meth:`Hub.since` with its
own cursor). A slow client therefore skips intermediate versions instead of queueing them:
memory is one payload per kind in the hub plus, per client, at most one message inside the
websocket's bounded send buffer. Writers never wait for readers (the lock only guards a dict
update).
"""

from __future__ import annotations

import secrets
import threading
from hmac import compare_digest


class Hub:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: dict[str, tuple[int, str]] = {}
        self._version = 0

    def put(self, kind: str, payload: str) -> None:
        with self._lock:
            self._version += 1
            self._items[kind] = (self._version, payload)

    def since(self, cursor: dict[str, int]) -> list[tuple[str, str]]:
        """Payloads newer than ``cursor`` (kind -> version sent), oldest first; updates it."""
        with self._lock:
            items = list(self._items.items())
        fresh = sorted((v, k, p) for k, (v, p) in items if v > cursor.get(k, 0))
        for v, k, _ in fresh:
            cursor[k] = v
        return [(k, p) for _, k, p in fresh]

    def latest(self, kind: str) -> str | None:
        with self._lock:
            item = self._items.get(kind)
        return None if item is None else item[1]

    def nbytes(self) -> int:
        with self._lock:
            return sum(len(p) for _, p in self._items.values())


def new_token() -> str:
    """The session token printed in the start-up URL (``secrets``: 128 random bits)."""
    return secrets.token_urlsafe(16)


def token_ok(given: object, expected: str) -> bool:
    """Constant-time comparison; anything that is not a non-empty string is refused."""
    return isinstance(given, str) and bool(given) and compare_digest(given.encode(),
                                                                      expected.encode())
