"""Errors the CLI's single error boundary turns into one clean line."""

from __future__ import annotations


class MonoexploreError(Exception):
    """Base class for every error that is the user's input, not a bug."""


class ConfigError(MonoexploreError):
    """A configuration value is missing, unknown or out of range."""


class RoomError(MonoexploreError):
    """A room file is malformed. ``field`` names the offending field (dotted path)."""

    def __init__(self, field: str, message: str, source: str | None = None) -> None:
        self.field = field
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}room field '{field}': {message}")


class CalibrationError(MonoexploreError):
    """A camera calibration file is malformed or inconsistent."""


class DatasetError(MonoexploreError):
    """A recorded dataset is missing files or has malformed rows."""


class SensorError(MonoexploreError):
    """A sensor packet is invalid (NaN, out of order, wrong size)."""
