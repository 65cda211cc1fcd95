"""Reading a recording back: messages in file order, one row per sample, CSV.

A recording is a rosbag2 bag directory or a single MCAP file (see `pendubot_lab.recording.bag`).
`read_messages` reads it in file order, also a file cut short by a crash (up to its last
complete record); `sample_table` joins the per-sample topics into one row per sample and
`write_csv` / `export_csv` write that table as CSV (`read_csv` reads it).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
import csv
import math
from pathlib import Path
import struct
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
import numpy as np
from rclpy.serialization import deserialize_message

from pendubot_lab.recording.bag import recording_files
from pendubot_msgs_py.controller_state import STATE_PREFIX, parse_controller_state
from pendubot_msgs_py.names import (
    CONTROLLER_STATE_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.wire import decode_encoders, decode_joint_states, decode_voltage

#: Topics with one message per loop sample in lockstep.
SAMPLE_TOPICS = (TRUE_STATE_TOPIC, ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC,
                 CONTROLLER_STATE_TOPIC)
#: Columns of `sample_table`, one row per sample (angles rad, rates rad/s, voltages V).
COLUMNS = ('t', 'q1', 'q1dot', 'q2', 'q2dot', 'y1', 'y2', 'q1_hat', 'q1dot_hat', 'q2_hat',
           'q2dot_hat', 'voltage', 'applied', 'u_law', 'phase', 'sigma', 'zeta')
#: Prefix of the columns of a balance law's other states (``state.<name>``, after COLUMNS).
STATE_COLUMN = STATE_PREFIX


def table_columns(table: Mapping[str, Any]) -> list[str]:
    """The columns of a table in order: `COLUMNS`, then its ``state.<name>`` ones sorted."""
    return list(COLUMNS) + sorted(k for k in table if k.startswith(STATE_COLUMN))


# ------------------------------------------------------------------------------ reading
def read_messages(path: str | Path,
                  on_truncated: Callable[[Exception], None] | None = None,
                  ) -> Iterator[tuple[Channel, Schema | None, Message]]:
    """Yield ``(channel, schema, message)`` in file order.

    path: a bag directory or an MCAP file (`pendubot_lab.recording.bag.recording_files`).

    Reads sequentially, so it also reads a file without summary or footer (its writer was
    killed): it stops at the first incomplete record and calls ``on_truncated(error)``.
    """
    for file in recording_files(path):
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        with open(file, 'rb') as stream:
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


#: The most samples in a row that `sample_stamps` takes for lost (more end the table).
MAX_LOST_RUN = 100_000


def sample_stamps(stamps: Sequence[int]) -> list[int]:
    """The sample times [ns] of sorted ``true_state`` stamps: from the first on at the
    step most common between neighbours, through gaps of whole steps (samples lost), up to
    a stamp off that grid (e.g. a restarted sim or a changed rate), which ends them."""
    if len(stamps) < 2:
        return list(stamps)
    steps, counts = np.unique(np.diff(np.asarray(stamps, dtype=np.int64)), return_counts=True)
    step = int(steps[np.argmax(counts)])
    rows = [stamps[0]]
    for stamp in stamps[1:]:
        gap = stamp - rows[-1]
        if step <= 0 or gap % step or gap // step > MAX_LOST_RUN:
            break
        rows.extend(range(rows[-1] + step, stamp + 1, step))
    return rows


def sample_table(path: str | Path, namespace: str = '', duration: float | None = None,
                 on_truncated: Callable[[Exception], None] | None = None,
                 ) -> dict[str, np.ndarray]:
    """One row per sample of a recording, columns `COLUMNS` (arrays of length N) and one
    ``state.<name>`` column per other state of the balance law (``nan`` where none).

    Rows are the sample times of `sample_stamps` (``true_state`` samples lost in between
    are rows of ``nan``), cut at ``duration`` [s] after the first when given.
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
    rows = sample_stamps(sorted(true))
    if duration is not None:
        rows = [r for r in rows if (r - rows[0]) * 1e-9 <= duration + 1e-9]
    stamps = np.array(rows, dtype=np.int64)
    columns = [np.array([true.get(s, (math.nan,) * 4) for s in rows]).reshape(-1, 4).T,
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
    extra = sorted({name for state in ctl.values() for name in state['states']}
                   - {'sigma', 'zeta'})
    for name in extra:
        table[STATE_COLUMN + name] = np.array(
            [ctl[s]['states'].get(name, math.nan) if s in ctl else math.nan for s in rows],
            dtype=float)
    return {key: table[key] for key in table_columns(table)}


def lockstep_commands(path: str | Path, namespace: str = '') -> np.ndarray:
    """The ``motor_voltage`` commands [V] of a lockstep recording, in the order sent: (M,).

    In lockstep every step is answered by exactly one command, so in a recording complete
    from step 0 the k-th command answers sample k; this is the voltage of a controller
    that publishes no ``controller_state`` (a ``Float64`` carries no stamp).
    """
    topic = resolve(MOTOR_VOLTAGE_TOPIC, namespace)
    return np.array([decode_voltage(msg.data) for channel, _schema, msg in read_messages(path)
                     if channel.topic == topic], dtype=float)


def with_commands(table: dict[str, np.ndarray], path: str | Path, namespace: str = ''
                  ) -> dict[str, np.ndarray]:
    """``table`` (a `sample_table` of a lockstep recording complete from step 0) with its
    ``voltage`` column from the `lockstep_commands` (nan where there is none), for a
    controller that publishes no ``controller_state``."""
    n = len(table['t'])
    sent = lockstep_commands(path, namespace)[:n]
    return {**table, 'voltage': np.append(sent, [math.nan] * (n - len(sent)))}


def write_csv(table: Mapping[str, np.ndarray], path: str | Path) -> None:
    """Write a table (columns `table_columns`) as CSV; floats with ``repr`` (exact round
    trip)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    names = table_columns(table)
    columns = [np.asarray(table[key]).tolist() for key in names]
    with open(path, 'w', newline='') as f:
        out = csv.writer(f)
        out.writerow(names)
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
               duration: float | None = None, commands: bool = False) -> int:
    """Write the `sample_table` of a recording as CSV; the number of rows. ``commands``:
    the voltage from ``motor_voltage`` (`with_commands`)."""
    table = sample_table(mcap_path, namespace, duration, on_truncated=lambda err: None)
    if commands:
        table = with_commands(table, mcap_path, namespace)
    write_csv(table, csv_path)
    return len(table['t'])
