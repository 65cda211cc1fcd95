"""Recording the lab's topics to a ROS 2 MCAP file, and reading it back.

`McapRecordWriter` writes an MCAP file with the ``ros2`` profile: one ``ros2msg`` schema per
message type (the ``.msg`` text with its dependencies appended, as ``ros2 bag`` writes it),
one ``cdr`` channel per topic and the messages exactly as the publisher serialised them.
It writes incrementally: a chunk is closed and flushed to the operating system every
``flush_interval`` seconds or ``chunk_size`` bytes, whichever comes first, so a process
that dies loses at most the chunk in progress. `close` writes the summary and footer.

`Recorder` is the node: it subscribes to `RECORDED_TOPICS` with ``RECORD_QOS`` as raw
(serialised) messages, so nothing is decoded while recording. In lockstep the sim may wait
for ``true_state`` subscribers before step 0 (``wait_for_true_state_subscribers``); the
recorder joins in stages (see `Recorder`) and subscribes to ``true_state`` last, so every
topic is recorded from step 0. ``true_state`` and ``controller_state`` have deep publisher
queues and arrive complete; the loop topics' publishers keep 10 messages, so a recorder
that stalls for ~0.1 s loses some of those (counted by `sample_table` as ``nan``).

`read_messages` reads a file back in file order, also a file cut short by a crash (up to
its last complete record); `sample_table` joins the per-sample topics into one row per
sample and `write_csv` / `export_csv` write that table as CSV.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
import csv
import importlib.util
import math
import os
from pathlib import Path
import re
import struct
import sys
import time
from typing import IO, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .controller_state import parse_controller_state
from .names import (
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    TRUE_STATE_TOPIC,
)
from .qos import RECORD_QOS
from .wire import decode_encoders, decode_joint_states

#: (topic, message type) recorded by default; ``true_state`` last (see the module docstring).
RECORDED_TOPICS: tuple[tuple[str, type], ...] = (
    (ENCODERS_TOPIC, JointState),
    (JOINT_STATES_TOPIC, JointState),
    (MOTOR_VOLTAGE_TOPIC, Float64),
    (CONTROLLER_STATE_TOPIC, DiagnosticStatus),
    (DIAGNOSTICS_TOPIC, DiagnosticArray),
    (TRUE_STATE_TOPIC, JointState),
)
#: Topics with one message per loop sample in lockstep.
SAMPLE_TOPICS = (TRUE_STATE_TOPIC, ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC,
                 CONTROLLER_STATE_TOPIC)
#: Columns of `sample_table`, one row per sample (angles rad, rates rad/s, voltages V).
COLUMNS = ('t', 'q1', 'q1dot', 'q2', 'q2dot', 'y1', 'y2', 'q1_hat', 'q1dot_hat', 'q2_hat',
           'q2dot_hat', 'voltage', 'applied', 'u_law', 'phase', 'sigma', 'zeta')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_SEPARATOR = '=' * 80


# ------------------------------------------------------------------ message definitions
def type_name(msg_type: type) -> str:
    """ROS 2 type name of a message class, e.g. ``'sensor_msgs/msg/JointState'``."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _share_dirs(package: str) -> list[Path]:
    """Where ``share/<package>`` may be: the ament prefixes, the package's own prefix."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:  # <prefix>/lib/pythonX.Y/site-packages/<package>
        prefixes.append(Path(spec.origin).resolve().parents[4])
    return [prefix / 'share' / package for prefix in [*prefixes, Path(sys.prefix)]]


def msg_file_text(name: str) -> str:
    """Text of the installed ``.msg`` file of ``'pkg/msg/Type'`` or ``'pkg/Type'``."""
    package, msg = name.split('/')[0], name.split('/')[-1]
    for share in _share_dirs(package):
        path = share / 'msg' / f'{msg}.msg'
        if path.is_file():
            return path.read_text()
    raise FileNotFoundError(f'no {msg}.msg of {package} under {_share_dirs(package)}')


def _dependencies(package: str, text: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``'pkg/Type'``, in order."""
    found: list[str] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = re.sub(r'(<=\d+)?(\[[^\]]*\])?$', '', line.split()[0])
        field_type = re.sub(r'<=\d+$', '', field_type)
        if field_type in _PRIMITIVES:
            continue
        parts = field_type.split('/')
        dep = f'{parts[0]}/{parts[-1]}' if len(parts) > 1 else f'{package}/{field_type}'
        if dep not in found:
            found.append(dep)
    return found


def message_definition(name: str) -> str:
    """The ``ros2msg`` schema text of ``name`` (``'pkg/msg/Type'``), as ``ros2 bag`` writes it.

    The type's own ``.msg`` text, then each dependency (depth first, each once) after a line
    of 80 ``=`` and a ``MSG: pkg/Type`` line.
    """
    seen: set[str] = set()

    def expand(type_: str) -> str:
        text = msg_file_text(type_)
        for dep in _dependencies(type_.split('/')[0], text):
            if dep not in seen:
                seen.add(dep)
                text += f'\n{_SEPARATOR}\nMSG: {dep}\n' + expand(dep)
        return text

    return expand(name)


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
        if metadata:
            self._writer.add_metadata('pendubot', {k: str(v) for k, v in metadata.items()})
        self.flush_interval = flush_interval
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.message_count = 0
        self.closed = False
        self._last_flush = time.monotonic()
        self.flush()

    def add_channel(self, topic: str, msg_type_name: str) -> int:
        """Register ``topic`` (fully qualified) carrying ``msg_type_name``; its channel id."""
        if topic in self.channels:
            return self.channels[topic]
        if msg_type_name not in self._schemas:
            self._schemas[msg_type_name] = self._writer.register_schema(
                msg_type_name, 'ros2msg', message_definition(msg_type_name).encode())
        self.channels[topic] = self._writer.register_channel(
            topic, 'cdr', self._schemas[msg_type_name])
        return self.channels[topic]

    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Add one serialised (CDR) message; flushes when ``flush_interval`` has passed."""
        if self.closed:
            return
        self._writer.add_message(channel_id, log_time_ns, data,
                                 log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence & 0xFFFFFFFF)
        self.message_count += 1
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
    """

    LOOP_TOPICS = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC)

    def __init__(self, writer: McapRecordWriter, namespace: str = '',
                 topics: tuple[tuple[str, type], ...] = RECORDED_TOPICS,
                 gate_timeout: float = 15.0, gate_delays: tuple[float, float] = (3.0, 0.3),
                 **node_kw: Any) -> None:
        super().__init__('pendubot_recorder', namespace=namespace or None, **node_kw)
        self.writer = writer
        self.counts = {topic: 0 for topic, _ in topics}
        self.first_stamp_ns: int | None = None
        self.last_stamp_ns: int | None = None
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

    def _subscribe(self, topic: str, msg_type: type):
        channel = self.writer.add_channel(self.resolve_topic_name(topic), type_name(msg_type))
        on_true_state = topic == TRUE_STATE_TOPIC

        def callback(data: bytes, info: dict) -> None:
            log_time = info.get('received_timestamp') or time.time_ns()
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


# ------------------------------------------------------------------------------ reading
def read_messages(path: str | Path,
                  on_truncated: Callable[[Exception], None] | None = None,
                  ) -> Iterator[tuple[Channel, Schema | None, Message]]:
    """Yield ``(channel, schema, message)`` in file order.

    Reads sequentially, so it also reads a file without summary or footer (its writer was
    killed): it stops at the first incomplete record and calls ``on_truncated(error)``.
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    yield channel, schemas.get(channel.schema_id), record
        except (McapError, struct.error, EOFError, ValueError) as err:
            if on_truncated is None:
                raise
            on_truncated(err)


def resolve(topic: str, namespace: str = '') -> str:
    """Fully qualified name of a topic as the recorder's channels carry it."""
    if topic.startswith('/'):
        return topic
    return '/'.join(('', namespace.strip('/'), topic)).replace('//', '/')


def sample_table(path: str | Path, namespace: str = '', duration: float | None = None,
                 on_truncated: Callable[[Exception], None] | None = None,
                 ) -> dict[str, np.ndarray]:
    """One row per sample of a recording, columns `COLUMNS` (arrays of length N).

    Rows are the ``true_state`` samples from the first one on while the stamps keep the
    first step (a gap ends the table), cut at ``duration`` [s] after the first when given.
    ``t`` is the stamp [s] from the first row; ``y*`` and ``applied`` come from
    ``encoders``, ``*_hat`` from ``joint_states``, the rest from ``controller_state``, each
    ``nan`` (``phase`` ``''``) where that message is missing from the recording;
    ``applied`` is the voltage applied over [t_k, t_k+1] (the next sample's ``encoders``
    effort, ``nan`` for the last row); ``phase`` is a str array.
    """
    names = {resolve(t, namespace): t for t in SAMPLE_TOPICS}
    found: dict[str, dict[int, Any]] = {t: {} for t in SAMPLE_TOPICS}
    for channel, _schema, msg in read_messages(path, on_truncated):
        topic = names.get(channel.topic)
        if topic in (TRUE_STATE_TOPIC, JOINT_STATES_TOPIC):
            stamp, x = decode_joint_states(msg.data, topic)
            found[topic][stamp] = x
        elif topic == ENCODERS_TOPIC:
            stamp, y, applied = decode_encoders(msg.data)
            found[topic][stamp] = (*y, applied)
        elif topic == CONTROLLER_STATE_TOPIC:
            state = parse_controller_state(deserialize_message(msg.data, DiagnosticStatus))
            found[topic][state['stamp_ns']] = state
    true, enc, est, ctl = (found[t] for t in (TRUE_STATE_TOPIC, ENCODERS_TOPIC,
                                              JOINT_STATES_TOPIC, CONTROLLER_STATE_TOPIC))
    rows: list[int] = []
    for stamp in sorted(true):
        if len(rows) >= 2 and stamp - rows[-1] != rows[1] - rows[0]:
            break
        if rows and duration is not None and (stamp - rows[0]) * 1e-9 > duration + 1e-9:
            break
        rows.append(stamp)
    stamps = np.array(rows, dtype=np.int64)
    columns = [np.array([true[s] for s in rows]).reshape(-1, 4).T,
               np.array([enc.get(s, (math.nan,) * 3) for s in rows]).reshape(-1, 3).T,
               np.array([est.get(s, (math.nan,) * 4) for s in rows]).reshape(-1, 4).T]
    table = dict(zip(('q1', 'q1dot', 'q2', 'q2dot', 'y1', 'y2', 'applied', 'q1_hat',
                      'q1dot_hat', 'q2_hat', 'q2dot_hat'), np.vstack(columns), strict=True))
    table['t'] = (stamps - (stamps[0] if rows else 0)) * 1e-9
    table['applied'] = np.append(table['applied'][1:], math.nan)[:len(rows)]
    none = dict.fromkeys(('voltage', 'u_law', 'sigma', 'zeta'), math.nan) | {'phase': ''}
    for key in ('voltage', 'u_law', 'sigma', 'zeta'):
        table[key] = np.array([ctl.get(s, none)[key] for s in rows], dtype=float)
    table['phase'] = np.array([ctl.get(s, none)['phase'] for s in rows], dtype=str)
    return {key: table[key] for key in COLUMNS}


def write_csv(table: Mapping[str, np.ndarray], path: str | Path) -> None:
    """Write a table (columns `COLUMNS`) as CSV; floats with ``repr`` (exact round trip)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    columns = [np.asarray(table[key]).tolist() for key in COLUMNS]
    with open(path, 'w', newline='') as f:
        out = csv.writer(f)
        out.writerow(COLUMNS)
        out.writerows(zip(*columns, strict=True))


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a table written by `write_csv`."""
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    cols = list(zip(*body, strict=True)) if body else [()] * len(header)
    return {key: (np.array(col, dtype=str) if key == 'phase' else np.array(col, dtype=float))
            for key, col in zip(header, cols, strict=True)}


def export_csv(mcap_path: str | Path, csv_path: str | Path, namespace: str = '',
               duration: float | None = None) -> int:
    """Write the `sample_table` of a recording as CSV; the number of rows."""
    table = sample_table(mcap_path, namespace, duration, on_truncated=lambda err: None)
    write_csv(table, csv_path)
    return len(table['t'])
