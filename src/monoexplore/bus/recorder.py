"""Record once at the bus: :class:`McapRecorder` writes every logged topic to an MCAP file with
ROS 2 schemas (``ros2msg`` text, CDR payloads via ``mcap-ros2-support``), readable by ``rosbags``
and Foxglove, and by :mod:`monoexplore.bus.reader` for replay.

Durability (tested by killing a recording subprocess, see ``docs/bus.md``):

* the open chunk is closed and the file flushed to the OS whenever its first message is
  ``flush_interval_s`` old, in wall time or in log time, whichever comes first;
* SIGINT (``KeyboardInterrupt``) or any exception leaving the ``with`` block: the file is
  finished (summary, index, footer) with every message published before the interrupt;
* SIGKILL / power cut: the file ends without a summary; everything up to the last closed chunk
  (at most ``flush_interval_s`` plus the queue before the kill) reads back with
  :func:`monoexplore.bus.reader.read_recording`, and ``reader.repair_recording`` rewrites it as
  a complete file for ``rosbags`` / Foxglove.

With ``threaded=True`` (default) a writer thread encodes and writes; the bus callback only
enqueues. Signals are delivered to the main thread, so an interrupt can never land inside a
half-written record. ``threaded=False`` writes inside ``publish`` (deterministic, for tests).
"""

from __future__ import annotations

import enum
import os
import queue
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as Ros2Writer

from monoexplore import __version__
from monoexplore.bus.bus import Bus, Subscription
from monoexplore.bus.errors import RecordingError
from monoexplore.bus.ros2_msgdefs import concatenated_msgdef
from monoexplore.bus.ros2_schemas import Codec, EncodeOptions, codec_for_type
from monoexplore.clock import s_to_ns
from monoexplore.errors import ConfigError

PROFILE_METADATA = "monoexplore"  # name of the metadata record written at the start


class Compression(enum.StrEnum):
    ZSTD = "zstd"
    LZ4 = "lz4"
    NONE = "none"


_MCAP_COMPRESSION = {Compression.ZSTD: CompressionType.ZSTD, Compression.LZ4: CompressionType.LZ4,
                     Compression.NONE: CompressionType.NONE}


@dataclass(frozen=True)
class RecorderConfig:
    flush_interval_s: float = 0.5  # (ours) bound on what a SIGKILL can lose
    chunk_size_bytes: int = 1 << 20  # mcap's default; a chunk also closes when this full
    compression: Compression = Compression.ZSTD
    threaded: bool = True
    queue_size: int = 512  # messages; a full queue blocks the publisher (back-pressure)
    fsync: bool = False  # also fsync at each flush (survives power loss, not only kill)
    encode: EncodeOptions = field(default_factory=EncodeOptions)

    def __post_init__(self) -> None:
        if not self.flush_interval_s > 0:
            raise ConfigError(f"recorder.flush_interval_s must be > 0, got "
                              f"{self.flush_interval_s}")
        if self.chunk_size_bytes < 1 or self.queue_size < 1:
            raise ConfigError("recorder.chunk_size_bytes and recorder.queue_size must be >= 1")
        Compression(self.compression)


def close_open_chunk(mcap_writer: Any) -> None:
    """Write the chunk in progress now. mcap 1.6's Python writer has no public call for this
    (only size-based closing); newer versions add ``Writer.flush()``, used when present."""
    flush = getattr(mcap_writer, "flush", None)
    if callable(flush):
        flush()
    else:
        mcap_writer._Writer__finalize_chunk()


_STOP = object()


class McapRecorder:
    """``with McapRecorder("run.mcap", bus): ...`` records every logged topic of ``bus``
    (or ``topics``) until the block ends. Log time = the bus clock at publication."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        bus: Bus,
        config: RecorderConfig | None = None,
        *,
        topics: Sequence[str] | None = None,
        metadata: Mapping[str, str] | None = None,
    ) -> None:
        self.path = FsPath(path)
        self.bus = bus
        self.config = config or RecorderConfig()
        names = [s.name for s in bus.registry.logged()] if topics is None else list(topics)
        self._codecs: dict[str, Codec] = {t: codec_for_type(bus.registry[t].msg_type)
                                          for t in names}
        self._metadata = {"version": __version__, **{str(k): str(v)
                                                     for k, v in (metadata or {}).items()}}
        self._subs: list[Subscription] = []
        self._queue: queue.Queue[Any] = queue.Queue(self.config.queue_size)
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._seq: dict[str, int] = dict.fromkeys(names, 0)
        self.written: dict[str, int] = dict.fromkeys(names, 0)
        self.flushes = 0
        self._chunk_t0: tuple[int, float] | None = None  # (log ns, wall s) of the open chunk
        self._state = "new"

    # --- lifecycle -----------------------------------------------------------------------------
    def __enter__(self) -> McapRecorder:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        if self._state != "new":
            raise RecordingError(f"recorder for {self.path} was already started")
        try:
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed by the writer's owner
        except OSError as exc:
            raise RecordingError(f"cannot create recording {self.path}: {exc}") from None
        cfg = self.config
        self._writer = Ros2Writer(self._file, chunk_size=cfg.chunk_size_bytes,
                                  compression=_MCAP_COMPRESSION[Compression(cfg.compression)])
        schemas = {}
        for codec in self._codecs.values():
            if codec.ros_type not in schemas:
                schemas[codec.ros_type] = self._writer.register_msgdef(
                    codec.ros_type, concatenated_msgdef(codec.ros_type))
        self._schemas = {t: schemas[c.ros_type] for t, c in self._codecs.items()}
        self._writer.add_metadata(PROFILE_METADATA, self._metadata)
        self._file.flush()
        self._state = "open"
        if cfg.threaded:
            self._thread = threading.Thread(target=self._run, name="mcap-recorder")
            self._thread.start()
        for topic in self._codecs:
            self._subs.append(self.bus.subscribe(topic, self._callback(topic)))

    def close(self) -> None:
        """Stop recording and finish the file (summary and index); idempotent."""
        if self._state != "open":
            return
        self._state = "closing"
        for sub in self._subs:
            sub.close()
        if self._thread is not None:
            self._queue.put(_STOP)  # the writer thread finishes the file even if join is cut
            self._thread.join()
        else:
            self._finish()
        self._state = "closed"
        if self._error is not None:
            raise RecordingError(f"recording {self.path} failed: {self._error}") from self._error

    # --- input ---------------------------------------------------------------------------------
    def _callback(self, topic: str) -> Any:
        clock = self.bus.clock
        return lambda msg: self.record(topic, msg, clock.now_ns())

    def record(self, topic: str, msg: object, log_time_ns: int) -> None:
        """Record one message (the bus subscriptions call this)."""
        if self._error is not None:
            raise RecordingError(f"recording {self.path} failed: {self._error}")
        if self._state in ("closing", "closed"):
            return  # published (by another thread) after the recording ended: not part of it
        if self._state != "open" or topic not in self._codecs:
            raise RecordingError(f"recorder for {self.path} is not recording {topic!r}"
                                 if self._state == "open" else
                                 f"recorder for {self.path} is not started")
        item = ("msg", topic, int(log_time_ns), msg)
        if self._thread is None:
            self._write(item)
        else:
            self._queue.put(item)

    def add_attachment(self, name: str, data: bytes, media_type: str, log_time_ns: int) -> None:
        """Store a file (e.g. the camera_info YAML) in the recording."""
        self._submit(("attachment", name, bytes(data), media_type, int(log_time_ns)))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._submit(("metadata", name, {str(k): str(v) for k, v in data.items()}))

    def _submit(self, item: tuple) -> None:
        if self._state != "open":
            raise RecordingError(f"recorder for {self.path} is "
                                 f"{'not started' if self._state == 'new' else self._state}")
        if self._thread is None:
            self._write(item)
        else:
            self._queue.put(item)

    # --- writing (writer thread, or inline) ----------------------------------------------------
    def _run(self) -> None:
        timeout = self.config.flush_interval_s / 4
        while True:
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                if not threading.main_thread().is_alive():
                    break  # interpreter exit without close(): still finish the file, no hang
                self._guarded(self._flush_if_due, None)
                continue
            if item is _STOP:
                break
            self._guarded(self._write, item)
        self._guarded(self._finish, always=True)

    def _guarded(self, fn: Any, *args: Any, always: bool = False) -> None:
        if self._error is not None and not always:
            return  # after a failure: drain without writing, so publishers never block
        try:
            fn(*args)
        except BaseException as exc:
            self._error = self._error or exc

    def _write(self, item: tuple) -> None:
        kind = item[0]
        if kind == "msg":
            _, topic, log_ns, msg = item
            self._write_message(topic, log_ns, msg)
        elif kind == "flush":
            self._flush_now()
        elif kind == "metadata":
            self._writer.add_metadata(item[1], item[2])
        else:
            _, name, data, media_type, log_ns = item
            self._writer.add_attachment(log_ns, log_ns, name, media_type, data)
        self._flush_if_due(item[2] if kind == "msg" else None)

    def _write_message(self, topic: str, log_ns: int, msg: object) -> None:
        codec = self._codecs[topic]
        try:
            payload = codec.encode(msg, self.config.encode)
        except Exception as exc:
            raise RecordingError(f"{topic}: cannot convert {type(msg).__name__} to "
                                 f"{codec.ros_type}: {exc}") from exc
        if codec.has_header:
            seq = int(msg.header.seq)  # type: ignore[attr-defined]
        else:
            seq = self._seq[topic]
            self._seq[topic] += 1
        self._writer.write_message(topic, self._schemas[topic], payload, log_time=log_ns,
                                   publish_time=log_ns, sequence=seq & 0xFFFFFFFF)
        self.written[topic] += 1
        if self._chunk_t0 is None:
            self._chunk_t0 = (log_ns, time.monotonic())

    def _flush_if_due(self, log_ns: int | None) -> None:
        if self._chunk_t0 is None:
            return
        t0_log, t0_wall = self._chunk_t0
        interval = self.config.flush_interval_s
        if (time.monotonic() - t0_wall >= interval
                or (log_ns is not None and log_ns - t0_log >= s_to_ns(interval))):
            self._flush_now()

    def flush(self) -> None:
        """Close the open chunk and push it to the OS now (queued behind pending messages)."""
        self._submit(("flush",))

    def _flush_now(self) -> None:
        close_open_chunk(self._writer._writer)
        self._file.flush()
        if self.config.fsync:
            os.fsync(self._file.fileno())
        self._chunk_t0 = None
        self.flushes += 1

    def _finish(self) -> None:
        try:
            self._writer.finish()
        finally:
            self._file.close()
