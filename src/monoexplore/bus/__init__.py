"""The nodes layer's message bus: topic registry, typed publish/subscribe, liveness checks, and
MCAP recording / reading with ROS 2 schemas. See ``docs/bus.md``.

May import ``messages``, ``clock``, ``config``, ``errors``, ``geometry`` -- never the autonomy
cores (``slam``, ``fusion``, ``control``, ``explore``) nor ``sim``, ``world``, ``eval``.
"""

from monoexplore.bus.bus import Bus, Inbox, InProcessTransport, Latest, Subscription, Transport
from monoexplore.bus.errors import RecordingError, TopicError
from monoexplore.bus.liveness import (
    InputStatus,
    InputWatch,
    Liveness,
    LivenessConfig,
    LivenessReport,
)
from monoexplore.bus.node import Worker
from monoexplore.bus.reader import (
    RecordedMessage,
    RecordingInfo,
    read_recording,
    repair_recording,
    replay,
    scan_recording,
)
from monoexplore.bus.recorder import Compression, McapRecorder, RecorderConfig
from monoexplore.bus.ros2_schemas import EncodeOptions, ImageFormat
from monoexplore.bus.topics import TOPICS, TopicRegistry, TopicSpec, default_registry

__all__ = [
    "TOPICS",
    "Bus",
    "Compression",
    "EncodeOptions",
    "ImageFormat",
    "InProcessTransport",
    "Inbox",
    "InputStatus",
    "InputWatch",
    "Latest",
    "Liveness",
    "LivenessConfig",
    "LivenessReport",
    "McapRecorder",
    "RecordedMessage",
    "RecorderConfig",
    "RecordingError",
    "RecordingInfo",
    "Subscription",
    "TopicError",
    "TopicRegistry",
    "TopicSpec",
    "Transport",
    "Worker",
    "default_registry",
    "read_recording",
    "repair_recording",
    "replay",
    "scan_recording",
]
