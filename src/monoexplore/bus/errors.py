"""The bus's errors, subclasses of the project's CLI-boundary errors (``monoexplore.errors``)."""

from __future__ import annotations

from monoexplore.errors import ConfigError, DatasetError


class TopicError(ConfigError):
    """A topic is unknown, registered twice, or used with the wrong message type (a wiring bug)."""


class RecordingError(DatasetError):
    """An MCAP recording cannot be written, read or decoded."""
