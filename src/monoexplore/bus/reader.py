"""Read an MCAP recording back into our messages (for replay and regression tests).

The file is read linearly, in the order the recorder wrote it (= publish order), so a recording
cut short by SIGKILL (no summary, a partial last chunk) reads back up to its last complete chunk.
:func:`repair_recording` rewrites such a file as a complete one (what ``mcap recover`` does) so
that tools that need the summary -- ``rosbags``, Foxglove's indexed loading -- open it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory

from monoexplore.bus.bus import Bus
from monoexplore.bus.errors import RecordingError
from monoexplore.bus.ros2_schemas import codec_for_ros_type
from monoexplore.clock import SimClock
from monoexplore.messages import Event, SlamReport


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    topic: str
    log_time_ns: int
    msg: Any
    sequence: int = 0


@dataclass
class RecordingInfo:
    path: str
    complete: bool = False  # the footer was reached (False: cut short, e.g. by SIGKILL)
    message_count: int = 0
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)  # topic -> (type, count)
    start_ns: int | None = None
    end_ns: int | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)


class _StrictFile:
    """A file whose short read raises EndOfFile: a cut anywhere in a record (a length field, a
    chunk body) then reads as truncation, never as a garbled record."""

    def __init__(self, f: Any) -> None:
        self._f = f

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        if n > 0 and len(data) < n:
            raise EndOfFile()
        return data


class _Records:
    """Iterate the records of an MCAP file linearly, stopping cleanly at a truncated tail."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self.complete = False
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def __iter__(self) -> Iterator[Any]:
        try:
            f = open(self.path, "rb")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise RecordingError(f"cannot open recording {self.path}: {exc}") from None
        with f:
            try:
                for rec in StreamReader(_StrictFile(f), validate_crcs=True).records:
                    self._track(rec)
                    yield rec
            except EndOfFile:
                return  # truncated (or empty): everything before the cut was yielded
            except InvalidMagic:
                raise RecordingError(f"{self.path} is not an MCAP file") from None
            except (McapError, CRCValidationError, ValueError) as exc:
                raise RecordingError(f"{self.path} is damaged: {exc}") from None

    def _track(self, rec: Any) -> None:
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Footer):
            self.complete = True

    def channel(self, msg: Message) -> Channel:
        try:
            return self.channels[msg.channel_id]
        except KeyError:
            raise RecordingError(f"{self.path}: message on undeclared channel "
                                 f"{msg.channel_id}") from None


def read_recording(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[RecordedMessage]:
    """Our messages from ``path`` in recorded order; only ``topics`` if given."""
    wanted = None if topics is None else set(topics)
    records = _Records(path)
    factory = DecoderFactory()
    for rec in records:
        if not isinstance(rec, Message):
            continue
        channel = records.channel(rec)
        if wanted is not None and channel.topic not in wanted:
            continue
        schema = records.schemas.get(channel.schema_id)
        msg = _decode(factory, schema, channel, rec)
        if channel.topic == "/slam/status" and isinstance(msg, Event):  # before the type
            msg = SlamReport.from_legacy(msg)
        yield RecordedMessage(channel.topic, rec.log_time, msg, rec.sequence)


def _decode(factory: DecoderFactory, schema: Schema | None, channel: Channel, rec: Message
            ) -> Any:
    where = f"{channel.topic} at log time {rec.log_time} ns"
    if schema is None:
        raise RecordingError(f"{where}: no schema")
    try:
        codec = codec_for_ros_type(schema.name)
        decoder = factory.decoder_for(channel.message_encoding, schema)
        if decoder is None:
            raise RecordingError(f"encoding {channel.message_encoding!r} / {schema.encoding!r}")
        return codec.decode(decoder(rec.data), rec.sequence)
    except Exception as exc:
        raise RecordingError(f"{where}: cannot decode {schema.name}: {exc}") from exc


def scan_recording(path: str | os.PathLike[str]) -> RecordingInfo:
    """What a recording holds (topics, counts, time span, metadata) without decoding payloads."""
    records = _Records(path)
    info = RecordingInfo(os.fspath(path))
    counts: dict[str, int] = {}
    for rec in records:
        if isinstance(rec, Message):
            topic = records.channel(rec).topic
            counts[topic] = counts.get(topic, 0) + 1
            info.message_count += 1
            info.start_ns = rec.log_time if info.start_ns is None else min(info.start_ns,
                                                                           rec.log_time)
            info.end_ns = rec.log_time if info.end_ns is None else max(info.end_ns, rec.log_time)
        elif isinstance(rec, Metadata):
            info.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            info.attachments.append(rec.name)
    info.complete = records.complete
    types = {c.topic: records.schemas[c.schema_id].name for c in records.channels.values()
             if c.schema_id in records.schemas}
    info.topics = {t: (types.get(t, ""), n) for t, n in counts.items()}
    return info


def repair_recording(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> RecordingInfo:
    """Copy every complete record of ``src`` (possibly cut short) into a finished file ``dst``."""
    if os.path.abspath(src) == os.path.abspath(dst):
        raise RecordingError("repair_recording needs a destination other than the source")
    records = _Records(src)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(dst, "wb") as out:
        writer = McapWriter(out, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="monoexplore repair_recording")
        for rec in records:
            if isinstance(rec, Schema):
                schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channel_ids[rec.id] = writer.register_channel(
                    rec.topic, rec.message_encoding, schema_ids.get(rec.schema_id, 0),
                    dict(rec.metadata))
            elif isinstance(rec, Message) and rec.channel_id in channel_ids:
                writer.add_message(channel_ids[rec.channel_id], rec.log_time, rec.data,
                                   rec.publish_time, rec.sequence)
            elif isinstance(rec, Metadata):
                writer.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                      rec.data)
        writer.finish()
    return scan_recording(dst)


def replay(messages: Iterable[RecordedMessage], bus: Bus, clock: SimClock,
           topics: Iterable[str] | None = None) -> int:
    """Publish recorded messages on ``bus`` in order, moving ``clock`` to each log time
    (never backwards). Returns how many were published."""
    wanted = None if topics is None else set(topics)
    n = 0
    for rm in messages:
        if wanted is not None and rm.topic not in wanted:
            continue
        if rm.log_time_ns > clock.now_ns():
            clock.set_ns(rm.log_time_ns)
        bus.publish(rm.topic, rm.msg)
        n += 1
    return n
