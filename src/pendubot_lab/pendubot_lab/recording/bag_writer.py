"""Writing a recording: a rosbag2 bag directory (or one MCAP file) of serialised messages.

`BagWriter` writes a bag directory as ``ros2 bag record -s mcap`` does (``metadata.yaml``
and one ``.mcap``, see `pendubot_lab.recording.bag`); `McapRecordWriter` writes the MCAP file
alone (the earlier layout; `open_writer` picks by the path). The MCAP file has the ``ros2``
profile: one ``ros2msg`` schema per message type (the ``.msg`` text with its dependencies
appended, as ``ros2 bag`` writes it), one ``cdr`` channel per topic with the metadata
``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` metadata record with
``ROS_DISTRO``, and the messages exactly as the publisher serialised them.
It writes incrementally: a chunk is closed and flushed to the operating system every
``flush_interval`` seconds or ``chunk_size`` bytes, whichever comes first, so a process
that dies loses at most the chunk in progress. `close` writes the summary and footer (and
the bag's ``metadata.yaml``).

A message goes into the chunk in progress as mcap's ``Writer.add_message`` puts it there
(the same record, message index entry and statistics; the files are byte for byte the
same, tested), in a few statements instead of a dozen calls: a lockstep recorder writes
thousands of messages a second on the cores the loop runs on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
import struct
import time
from typing import IO, Any

from mcap._chunk_builder import ChunkBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer
from rclpy.qos import QoSProfile

from pendubot_lab.recording.bag import (
    METADATA_FILE,
    bag_file_name,
    channel_metadata,
    message_definition,
    metadata_yaml,
    ros_distro,
)

#: An MCAP Message record's opcode, length and fields before the data (channel id,
#: sequence, log time, publish time).
_MESSAGE_RECORD = struct.Struct('<BQHIQQ')
_MESSAGE_FIELDS_SIZE = _MESSAGE_RECORD.size - 9  # the record's length counts from here


class _ChunkMessages:
    """Adds messages to the chunk in progress of an mcap ``Writer`` (version 1.6) as its
    ``add_message`` does, without its per-message objects and calls."""

    def __init__(self, writer: Writer, chunk_size: int) -> None:
        # the Writer's private parts, on purpose (the class docstring)
        self.chunk: ChunkBuilder = writer._Writer__chunk_builder  # type: ignore[attr-defined]
        self.statistics = writer._Writer__statistics  # type: ignore[attr-defined]
        self.chunk_size = chunk_size
        self.finalize_if_full = writer._Writer__maybe_finalize_chunk  # type: ignore[attr-defined]

    def add(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
            sequence: int) -> None:
        chunk, stats = self.chunk, self.statistics
        buffer = chunk.record_writer._buffer  # a new one after each chunk
        offset = buffer.tell()
        buffer.write(_MESSAGE_RECORD.pack(Opcode.MESSAGE, _MESSAGE_FIELDS_SIZE + len(data),
                                          channel_id, sequence, log_time, publish_time))
        buffer.write(data)
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id, [])
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        if buffer.tell() > self.chunk_size:
            self.finalize_if_full()


def _message_adder(writer: Writer, chunk_size: int) -> Any:
    """``add(channel_id, log_time, data, publish_time, sequence)`` for ``writer``: the
    direct one where the mcap version is the one it was written for, else its own."""
    if (isinstance(getattr(writer, '_Writer__chunk_builder', None), ChunkBuilder)
            and hasattr(writer, '_Writer__statistics')
            and hasattr(writer, '_Writer__maybe_finalize_chunk')):
        return _ChunkMessages(writer, chunk_size).add
    return writer.add_message


class McapRecordWriter:
    """A ROS 2 MCAP file written incrementally (see the module docstring).

    ``chunk_size`` [bytes, uncompressed] and ``flush_interval`` [s, wall clock] bound what a
    crash can lose; ``metadata`` is written as a metadata record named ``'pendubot'``.
    """

    def __init__(self, path: str | Path, chunk_size: int = 128 * 1024,
                 flush_interval: float = 0.5,
                 compression: CompressionType = CompressionType.ZSTD,
                 metadata: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, 'wb')  # closed by close()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._add_message = _message_adder(self._writer, chunk_size)
        self._writer.start(profile='ros2', library='pendubot_msgs_py recorder')
        self._writer.add_metadata('rosbag2', {'ROS_DISTRO': ros_distro()})
        if metadata:
            self._writer.add_metadata('pendubot', {k: str(v) for k, v in metadata.items()})
        self.flush_interval = flush_interval
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        #: per channel id: name, type, offered_qos_profiles, type_hash, count
        self.topics: dict[int, dict[str, Any]] = {}
        self.first_log_ns: int | None = None
        self.last_log_ns: int | None = None
        self.message_count = 0
        self.closed = False
        self._closing_metadata: dict[str, str] = {}
        self._last_flush = time.monotonic()
        self.flush()

    def add_channel(self, topic: str, msg_type_name: str,
                    qos_profiles: Sequence[QoSProfile] = ()) -> int:
        """Register ``topic`` (fully qualified) carrying ``msg_type_name``; its channel id.

        qos_profiles: what the topic's publishers offer (its ``offered_qos_profiles``).
        """
        if topic in self.channels:
            return self.channels[topic]
        if msg_type_name not in self._schemas:
            self._schemas[msg_type_name] = self._writer.register_schema(
                msg_type_name, 'ros2msg', message_definition(msg_type_name).encode())
        meta = channel_metadata(msg_type_name, qos_profiles)
        channel = self._writer.register_channel(topic, 'cdr', self._schemas[msg_type_name],
                                                meta)
        self.channels[topic] = channel
        self.topics[channel] = {'name': topic, 'type': msg_type_name, 'count': 0,
                                'offered_qos_profiles': meta['offered_qos_profiles'],
                                'type_hash': meta['topic_type_hash']}
        return channel

    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Add one serialised (CDR) message; flushes when ``flush_interval`` has passed."""
        if self.closed:
            return
        self._add_message(channel_id, log_time_ns, data,
                          log_time_ns if publish_time_ns is None else publish_time_ns,
                          sequence & 0xFFFFFFFF)
        self.message_count += 1
        self.topics[channel_id]['count'] += 1
        if self.first_log_ns is None or log_time_ns < self.first_log_ns:
            self.first_log_ns = log_time_ns
        if self.last_log_ns is None or log_time_ns > self.last_log_ns:
            self.last_log_ns = log_time_ns
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def maybe_flush(self) -> None:
        """Flush if ``flush_interval`` has passed since the last flush."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the operating system."""
        if not self.closed:
            self._writer.flush()
            self._last_flush = time.monotonic()

    def update_metadata(self, values: Mapping[str, object]) -> None:
        """Values known only at the end (e.g. messages lost), written by `close`: a metadata
        record ``'pendubot_recording'``; a bag directory also has them in ``custom_data``."""
        self._closing_metadata.update({str(k): str(v) for k, v in values.items()})

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            if self._closing_metadata:
                self._writer.add_metadata('pendubot_recording', self._closing_metadata)
            self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self) -> McapRecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class BagWriter(McapRecordWriter):
    """A rosbag2 bag directory: ``directory/metadata.yaml`` and ``directory/<name>_0.mcap``.

    ``metadata`` also goes to the ``custom_data`` of ``metadata.yaml``. A recording already
    in ``directory`` is replaced. ``metadata.yaml`` is written at the start (no messages)
    and by `close`; a recording whose writer was killed reads back without it.
    """

    def __init__(self, directory: str | Path, **kw: Any) -> None:
        self.directory = Path(directory)
        if self.directory.suffix == '.mcap' or self.directory.is_file():
            raise ValueError(f'a bag directory, not a file: {self.directory}')
        self.directory.mkdir(parents=True, exist_ok=True)
        for old in [*self.directory.glob('*.mcap'), self.directory / METADATA_FILE]:
            old.unlink(missing_ok=True)
        self.custom_data = dict(kw.get('metadata') or {})
        super().__init__(self.directory / bag_file_name(self.directory), **kw)
        self.write_metadata()

    def write_metadata(self) -> None:
        """Write ``metadata.yaml`` for what has been written so far."""
        text = metadata_yaml(self.path.name, list(self.topics.values()),
                             self.first_log_ns or 0, self.last_log_ns or 0, self.custom_data)
        tmp = self.directory / f'{METADATA_FILE}.tmp'
        tmp.write_text(text)
        tmp.replace(self.directory / METADATA_FILE)

    def update_metadata(self, values: Mapping[str, object]) -> None:
        super().update_metadata(values)
        self.custom_data.update({str(k): str(v) for k, v in values.items()})

    def close(self) -> None:
        if self.closed:
            return
        super().close()
        self.write_metadata()


def open_writer(path: str | Path, **kw: Any) -> McapRecordWriter:
    """A `BagWriter` for a directory path, a `McapRecordWriter` for a ``.mcap`` path."""
    return McapRecordWriter(path, **kw) if Path(path).suffix == '.mcap' else BagWriter(path, **kw)
