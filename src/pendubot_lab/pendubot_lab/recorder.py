"""Recording the lab's topics as a rosbag2 bag directory (or one MCAP file), reading it back.

`BagWriter` writes a bag directory as ``ros2 bag record -s mcap`` does (``metadata.yaml``
and one ``.mcap``, see `pendubot_lab.bag`); `McapRecordWriter` writes the MCAP file
alone (the earlier layout; `open_writer` picks by the path). The MCAP file has the ``ros2``
profile: one ``ros2msg`` schema per message type (the ``.msg`` text with its dependencies
appended, as ``ros2 bag`` writes it), one ``cdr`` channel per topic with the metadata
``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` metadata record with
``ROS_DISTRO``, and the messages exactly as the publisher serialised them.
It writes incrementally: a chunk is closed and flushed to the operating system every
``flush_interval`` seconds or ``chunk_size`` bytes, whichever comes first, so a process
that dies loses at most the chunk in progress. `close` writes the summary and footer (and
the bag's ``metadata.yaml``).

`Recorder` is the node: it subscribes to `RECORDED_TOPICS` with ``RECORD_QOS`` as raw
(serialised) messages, so nothing is decoded while recording. In lockstep the sim may wait
for ``true_state`` subscribers before step 0 (``wait_for_true_state_subscribers``); the
recorder joins in stages (see `Recorder`) and subscribes to ``true_state`` last, so every
topic is recorded from step 0. ``true_state`` and ``controller_state`` have deep publisher
queues and arrive complete; the loop topics' publishers keep 10 messages, so a recorder
that stalls for ~0.1 s loses some of those (counted by `sample_table` as ``nan``). With
``sim_time`` (lockstep) the log times are simulated time, so a replay runs at the recorded
pace.

`read_messages` reads a recording back in file order, also a file cut short by a crash (up
to its last complete record); `sample_table` joins the per-sample topics into one row per
sample and `write_csv` / `export_csv` write that table as CSV.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
import struct
import time
from typing import IO, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mcap.writer import CompressionType, Writer
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_msgs_py.names import (
    CLOCK_TOPIC,
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS, LOOP_QOS, RECORD_QOS

from .bag import (
    METADATA_FILE,
    bag_file_name,
    channel_metadata,
    message_definition,
    metadata_yaml,
    msg_file_text,
    ros_distro,
    type_name,
)
from .recording import (
    COLUMNS,
    SAMPLE_TOPICS,
    export_csv,
    read_csv,
    read_messages,
    resolve,
    sample_table,
    write_csv,
)

#: (topic, message type) recorded by default; ``true_state`` last (see the module docstring).
RECORDED_TOPICS: tuple[tuple[str, type], ...] = (
    (ENCODERS_TOPIC, JointState),
    (JOINT_STATES_TOPIC, JointState),
    (MOTOR_VOLTAGE_TOPIC, Float64),
    (CONTROLLER_STATE_TOPIC, DiagnosticStatus),
    (DIAGNOSTICS_TOPIC, DiagnosticArray),
    (TRUE_STATE_TOPIC, JointState),
)
#: The QoS each topic's publishers offer in the lab's nodes (recorded when the recorder
#: subscribes before any publisher is discovered).
INTERFACE_QOS = {ENCODERS_TOPIC: LOOP_QOS, JOINT_STATES_TOPIC: LOOP_QOS,
                 MOTOR_VOLTAGE_TOPIC: LOOP_QOS, CONTROLLER_STATE_TOPIC: RECORD_QOS,
                 TRUE_STATE_TOPIC: RECORD_QOS, DIAGNOSTICS_TOPIC: DIAGNOSTICS_QOS}
__all__ = ['COLUMNS', 'INTERFACE_QOS', 'RECORDED_TOPICS', 'SAMPLE_TOPICS', 'BagWriter',
           'McapRecordWriter', 'Recorder', 'export_csv', 'header_stamp_ns',
           'message_definition', 'msg_file_text', 'open_writer', 'read_csv', 'read_messages',
           'resolve', 'sample_table', 'type_name', 'write_csv']


# ------------------------------------------------------------------------------ writing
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
        self._writer.add_message(channel_id, log_time_ns, data,
                                 log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence & 0xFFFFFFFF)
        self.message_count += 1
        self.topics[channel_id]['count'] += 1
        if self.first_log_ns is None:
            self.first_log_ns = log_time_ns
        self.first_log_ns = min(self.first_log_ns, log_time_ns)
        self.last_log_ns = max(self.last_log_ns or 0, log_time_ns)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush if ``flush_interval`` has passed since the last flush."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the operating system."""
        if not self.closed:
            self._writer.flush()
            self._last_flush = time.monotonic()

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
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

    def close(self) -> None:
        if self.closed:
            return
        super().close()
        self.write_metadata()


def open_writer(path: str | Path, **kw: Any) -> McapRecordWriter:
    """A `BagWriter` for a directory path, a `McapRecordWriter` for a ``.mcap`` path."""
    return McapRecordWriter(path, **kw) if Path(path).suffix == '.mcap' else BagWriter(path, **kw)


def header_stamp_ns(data: bytes) -> int:
    """Stamp [ns] of a serialised message that starts with a ``std_msgs/Header``."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


# ----------------------------------------------------------------------------- the node
class Recorder(Node):
    """Records ``topics`` (relative names resolve in the node's namespace) to ``writer``.

    ``counts`` holds the number of messages per topic (keys as given in ``topics``);
    ``first_stamp_ns``/``last_stamp_ns`` the ``true_state`` stamps seen.

    Subscribing to a loop topic makes the recorder count as a reader of it, and the lab's
    nodes start (lockstep sim) or stop holding an answer (observer, controller) once a
    topic has any reader: were the recorder matched before the graph's own reader, an
    answer could go to the recorder only. So it joins in stages: first the topics outside
    the loop; ``gate_delays[0]`` seconds after the loop (``encoders``, ``joint_states``,
    ``motor_voltage``) shows its own readers and writers, the loop topics (the delay lets
    the graph's own discovery finish: 1 s was measured to be too short about once in 12
    starts, 3 s never failed in 36); ``gate_delays[1]`` seconds after every one of those has
    a writer, ``true_state``, which a lockstep sim may wait for. After ``gate_timeout``
    seconds (wall clock) it subscribes to whatever is left regardless.

    ``sim_time`` (lockstep): a ``JointState`` sample is logged at its stamp (its sample
    time), any other message at the newest simulated time seen, from ``/clock``
    (``<namespace>/clock`` in a namespace, as the launcher remaps it) or a sample stamp, as
    ``ros2 bag record --use-sim-time`` logs on the ``/clock`` time; without it, at the time
    the message was received (wall clock). Each channel
    records the QoS its publishers offer when it is subscribed (`INTERFACE_QOS` when none is
    discovered yet).
    """

    LOOP_TOPICS = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC)

    def __init__(self, writer: McapRecordWriter, namespace: str = '',
                 topics: tuple[tuple[str, type], ...] = RECORDED_TOPICS,
                 gate_timeout: float = 15.0, gate_delays: tuple[float, float] = (3.0, 0.3),
                 sim_time: bool = False, **node_kw: Any) -> None:
        super().__init__('pendubot_recorder', namespace=namespace or None, **node_kw)
        self.writer = writer
        self.counts = {topic: 0 for topic, _ in topics}
        self.first_stamp_ns: int | None = None
        self.last_stamp_ns: int | None = None
        self.sim_time_ns = 0 if sim_time else None
        if sim_time:
            self.create_subscription(Clock, 'clock' if namespace.strip('/') else CLOCK_TOPIC,
                                     self._on_clock, 10, raw=True)
        stage = {t: 2 if t == TRUE_STATE_TOPIC else 1 if t in self.LOOP_TOPICS else 0
                 for t, _ in topics}
        self._stages = [[(t, m) for t, m in topics if stage[t] == k] for k in range(3)]
        self._subs = []
        self._stage = 0
        self._next_stage()
        self._gate_start = time.monotonic()
        self._ready_since: float | None = None
        self._gate_timeout, self._gate_delays = gate_timeout, gate_delays
        self._gate_timer = self.create_timer(0.02, self._open_gate)
        self.create_timer(max(writer.flush_interval / 2, 0.01), writer.maybe_flush)

    def _on_clock(self, data: bytes) -> None:
        self.sim_time_ns = header_stamp_ns(data)  # Clock starts with its Time, like a Header

    def offered_qos(self, topic: str) -> list[QoSProfile]:
        """The QoS profiles the publishers of ``topic`` offer (`INTERFACE_QOS` if none)."""
        infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
        return [i.qos_profile for i in infos] or [INTERFACE_QOS.get(topic, RECORD_QOS)]

    def _subscribe(self, topic: str, msg_type: type):
        channel = self.writer.add_channel(self.resolve_topic_name(topic), type_name(msg_type),
                                          self.offered_qos(topic))
        on_true_state = topic == TRUE_STATE_TOPIC
        stamped = msg_type is JointState

        def callback(data: bytes, info: dict) -> None:
            if self.sim_time_ns is None:
                log_time = info.get('received_timestamp') or time.time_ns()
            elif stamped:  # a sample: logged at its sample time
                log_time = header_stamp_ns(data)
                self.sim_time_ns = max(self.sim_time_ns, log_time)
            else:
                log_time = self.sim_time_ns
            self.writer.write(channel, data, log_time, info.get('source_timestamp') or None,
                              info.get('publication_sequence_number') or 0)
            self.counts[topic] += 1
            if on_true_state:
                self.last_stamp_ns = header_stamp_ns(data)
                if self.first_stamp_ns is None:
                    self.first_stamp_ns = self.last_stamp_ns

        return self.create_subscription(msg_type, topic, callback, RECORD_QOS, raw=True)

    def _next_stage(self) -> None:
        self._subs += [self._subscribe(t, m) for t, m in self._stages[self._stage]]
        self._stage += 1
        self._ready_since = None

    def _stage_ready(self) -> bool:
        """Whether the condition for subscribing the next stage holds (class docstring)."""
        loop = [self.resolve_topic_name(t) for t in self.LOOP_TOPICS]
        if self._stage == 1:
            return all(self.count_subscribers(n) and self.count_publishers(n) for n in loop)
        return all(s.get_publisher_count() for s in self._subs
                   if s.topic_name.rsplit('/', 1)[-1] in SAMPLE_TOPICS)

    def _open_gate(self) -> None:
        now = time.monotonic()
        if self._ready_since is None and self._stage_ready():
            self._ready_since = now
        if now - self._gate_start > self._gate_timeout:
            while self._stage < len(self._stages):
                self._next_stage()
        elif (self._ready_since is not None
              and now - self._ready_since >= self._gate_delays[self._stage - 1]):
            self._next_stage()
        if self._stage == len(self._stages):
            self._gate_timer.cancel()

    def sim_time(self) -> float:
        """Seconds from the first ``true_state`` stamp recorded to the newest."""
        if self.first_stamp_ns is None or self.last_stamp_ns is None:
            return 0.0
        return (self.last_stamp_ns - self.first_stamp_ns) * 1e-9
