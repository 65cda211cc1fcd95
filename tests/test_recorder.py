"""The recorder: ROS 2 MCAP files that read back complete, in order, after a clean stop,
a SIGINT or a SIGKILL of the recording process."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from pendubot_lab.recording.bag import message_definition, type_name
from pendubot_lab.recording.bag_writer import McapRecordWriter
from pendubot_lab.recording.reading import read_messages, sample_table
from pendubot_lab.recording.recorder import RECORDED_TOPICS
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_lab.rig.launcher import GraphOptions, GraphProcesses
from pendubot_lab.studies.case_recording import record_case
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_msgs_py.controller_state import make_controller_state
from pendubot_msgs_py.conversions import make_encoders, make_true_state
from pendubot_msgs_py.wire import header_stamp_ns

from testkit.rig import RECORD_SCRIPT, TYPES, domain_id
from testkit.waiting import wait_until

DT_NS = 2_000_000


def decoded(path: Path) -> list[tuple[str, str, object]]:
    """(topic, schema name, decoded message) in file order, with mcap + mcap_ros2."""
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(c.topic, s.name, m) for s, c, _, m in
                reader.iter_decoded_messages(log_time_order=False)]


# ----------------------------------------------------------------------------- offline
def test_schemas_are_ros2msg_text_with_dependencies_like_ros2_bag() -> None:
    text = message_definition('sensor_msgs/msg/JointState')
    assert text.startswith('# This is a message that holds data')
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
    assert '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' in text
    diag = message_definition('diagnostic_msgs/msg/DiagnosticArray')
    assert [line for line in diag.splitlines() if line.startswith('MSG: ')] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
        'MSG: diagnostic_msgs/DiagnosticStatus', 'MSG: diagnostic_msgs/KeyValue']
    assert message_definition('std_msgs/msg/Float64').split('\n')[-2] == 'float64 data'
    assert {type_name(t) for _, t in RECORDED_TOPICS} == set(TYPES.values())


def test_writer_round_trip_and_data_on_disk_before_close(tmp_path: Path) -> None:
    path = tmp_path / 'offline.mcap'
    writer = McapRecordWriter(path, flush_interval=0.05)
    true = writer.add_channel('/true_state', 'sensor_msgs/msg/JointState')
    volt = writer.add_channel('/motor_voltage', 'std_msgs/msg/Float64')
    state = writer.add_channel('/controller_state', 'diagnostic_msgs/msg/DiagnosticStatus')
    diag = writer.add_channel('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
    enc = writer.add_channel('/encoders', 'sensor_msgs/msg/JointState')
    for k in range(50):
        x = (0.1 * k, 1.0, -0.2 * k, 2.0)
        writer.write(true, serialize_message(make_true_state(k * DT_NS, x)), k + 1)
        writer.write(enc, serialize_message(make_encoders(k * DT_NS, (x[0], x[2]), 0.5)), k + 1)
        writer.write(volt, serialize_message(Float64(data=0.25 * k)), k + 1)
        writer.write(state, serialize_message(make_controller_state(
            k * DT_NS, 'balance', 'conditional', 0.1 * k, 0.1 * k - 1.6, -1.6, 0.01, 0.0)), k + 1)
    status = DiagnosticStatus(name='x', values=[KeyValue(key='a', value='1')])
    writer.write(diag, serialize_message(DiagnosticArray(status=[status])), 60)
    time.sleep(0.06)
    writer.maybe_flush()
    before_close = [(c.topic, m) for c, _, m in read_messages(path, lambda err: None)]
    assert len(before_close) == 201, 'a flushed chunk is not on disk before close'
    writer.close()
    writer.close()  # idempotent
    messages = decoded(path)
    assert len(messages) == 201
    stamps = [header_stamp_ns(m.data) for c, m in before_close if c == '/true_state']
    assert stamps == [k * DT_NS for k in range(50)]
    volts = [m.data for topic, _, m in messages if topic == '/motor_voltage']
    assert volts == [0.25 * k for k in range(50)]
    last_state = [m for topic, _, m in messages if topic == '/controller_state'][-1]
    assert last_state.message == 'balance' and last_state.values[0].value == str(49 * DT_NS)
    assert [m for t, _, m in messages if t == '/diagnostics'][0].status[0].values[0].key == 'a'
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == 201
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}


def test_writer_files_are_those_of_mcap_add_message_byte_for_byte(tmp_path: Path) -> None:
    """The writer's own way into the chunk makes the file mcap's Writer.add_message makes:
    messages on several channels, log times out of order, chunks closed by size and by
    flushes, a sequence number beyond 32 bits."""
    rng = np.random.default_rng(3)
    messages = [(int(rng.integers(3)), bytes(rng.integers(0, 256, int(rng.integers(0, 300)),
                                                          dtype=np.uint8)),
                 int(rng.integers(0, 10**12)), int(rng.integers(0, 2**40)))
                for _ in range(3000)]
    files = []
    for name, mcap_itself in (('own.mcap', False), ('mcap.mcap', True)):
        writer = McapRecordWriter(tmp_path / name, chunk_size=16 * 1024, flush_interval=1e9)
        if mcap_itself:
            writer._add_message = writer._writer.add_message
        else:
            assert writer._add_message != writer._writer.add_message
        channels = [writer.add_channel(f'/topic{i}', 'std_msgs/msg/Float64') for i in range(3)]
        for k, (channel, data, log_time, sequence) in enumerate(messages):
            writer.write(channels[channel], data, log_time, log_time + k if k % 2 else None,
                         sequence)
            if k % 700 == 0:
                writer.flush()
        writer.close()
        files.append((tmp_path / name).read_bytes())
    assert files[0] == files[1]
    assert len(decoded_raw(tmp_path / 'own.mcap')) == len(messages)


def decoded_raw(path: Path) -> list:
    with open(path, 'rb') as f:
        return list(make_reader(f).iter_messages(log_time_order=False))


# ------------------------------------------------------------------------ on the graph
@pytest.mark.graph
def test_lockstep_recording_has_every_message_from_step_0_in_order(tmp_path: Path) -> None:
    """Every true_state and controller_state message from step 0, in order, with the right
    schemas; the loop topics from step 0 and in order. The loop topics' publishers keep
    only 10 messages (LOOP_QOS), so a recorder starved of CPU for ~0.1 s on a loaded
    machine loses a burst of them (see the stall test below): their count is reported,
    not required."""
    path = tmp_path / 'lockstep.mcap'
    seconds = 2.0
    record_case(THESIS_CASES[3], seconds, path, domain_id(), timeout=60.0)
    messages = decoded(path)
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == len(messages)
    assert {c.topic: summary.schemas[c.schema_id].name
            for c in summary.channels.values()} == TYPES
    n = int(seconds * 500) + 1
    by_topic: dict[str, list] = {t: [] for t in TYPES}
    for topic, schema, msg in messages:
        assert schema == TYPES[topic]
        by_topic[topic].append(msg)

    def stamps(topic: str) -> list[int]:
        return [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in by_topic[topic]]

    got = stamps('/true_state')
    assert len(got) >= n, f'true_state: {len(got)} of {n} samples'
    assert got == [k * DT_NS for k in range(len(got))], 'true_state: gap or disorder'
    states = by_topic['/controller_state']
    assert [int(m.values[0].value) for m in states] == [k * DT_NS for k in range(len(states))]
    assert len(states) >= n
    for topic in ('/encoders', '/joint_states'):
        loop = np.array(stamps(topic))
        assert loop[0] == 0 and np.all(np.diff(loop) > 0), f'{topic} out of order'
        assert np.all(loop % DT_NS == 0)
    volts = [m.data for m in by_topic['/motor_voltage']]
    assert set(volts) <= {float(m.values[4].value) for m in states}
    assert volts[0] == float(states[0].values[4].value)
    assert by_topic['/diagnostics'], 'no /diagnostics recorded'
    table = sample_table(path, duration=seconds)
    assert len(table['t']) == n
    np.testing.assert_array_equal(table['t'], np.arange(n) * DT_NS * 1e-9)
    lost = n - np.count_nonzero(~np.isnan(table['y1']))
    print(f'encoders messages missing from the recording: {lost} of {n}')


def start_recorder(path: Path, dom: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(RECORD_SCRIPT), '--output', str(path),
                             '--domain-id', str(dom)], env=localhost_only_env(dom),
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                            start_new_session=True)


def written(paths: list[Path], size: int) -> bool:
    """Whether every file at ``paths`` holds more than ``size`` bytes."""
    return all(p.exists() and p.stat().st_size > size for p in paths)


def holds(path: Path, topic: str) -> bool:
    """Whether the recording being written at ``path`` holds a message of ``topic`` (read up
    to its last flushed chunk)."""
    return any(c.topic == topic for c, _, _ in read_messages(path, lambda err: None))


@pytest.mark.graph
def test_sigint_closes_the_file_and_sigkill_keeps_what_was_flushed(tmp_path: Path) -> None:
    """Finding: a SIGKILLed recording has no summary or footer. mcap's seeking reader
    (``make_reader`` on a file) refuses it; the non-seeking reader in file order, and
    `read_messages`, return every message up to the last complete chunk (flushed every
    0.5 s), then stop at the cut.

    Also pinned: the SIGINTed recorder is first stopped (SIGSTOP) for 1 s. Afterwards
    neither true_state nor encoders has a gap: the publishers keep more than 1 s of
    messages (RECORD_QOS, LOOP_WRITER_QOS) and re-send what the stalled reader missed."""
    dom = domain_id()
    graph = GraphProcesses(GraphOptions(clock='realtime', mode='conditional',
                                        disturbance=-1.6, domain_id=dom),
                           stdout=subprocess.DEVNULL)
    paths = [tmp_path / 'sigint.mcap', tmp_path / 'sigkill.mcap']
    recorders = []
    try:
        graph.start()
        recorders = [start_recorder(p, dom) for p in paths]
        assert wait_until(lambda: written(paths, 150_000), 60.0), 'the recorders wrote too little'
        # the stall must hit the encoders
        assert wait_until(lambda: holds(paths[0], '/encoders'), 60.0), 'no /encoders recorded'
        os.killpg(recorders[0].pid, signal.SIGSTOP)
        time.sleep(1.0)
        os.killpg(recorders[0].pid, signal.SIGCONT)
        # > 1 s of every topic after it
        assert wait_until(lambda: written(paths, 1_000_000), 60.0), 'the recorders stopped'
        os.killpg(recorders[1].pid, signal.SIGKILL)
        os.killpg(recorders[0].pid, signal.SIGINT)
        assert recorders[0].wait(timeout=20) == 0
        assert recorders[1].wait(timeout=5) == -signal.SIGKILL
    finally:
        for p in recorders:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        graph.stop()
    clean = decoded(paths[0])
    def stamps(topic: str) -> list[int]:
        return [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for t, _, m in clean
                if t == topic]

    true_clean = stamps('/true_state')
    assert len(true_clean) > 500
    assert np.all(np.diff(true_clean) == DT_NS), 'true_state gap after the stall'
    assert np.all(np.diff(stamps('/encoders')) == DT_NS), 'encoders gap after a 1 s stall'
    table = sample_table(paths[0])
    assert paths[0].with_suffix('.csv').exists() and len(table['t']) > 400

    killed = paths[1]
    with open(killed, 'rb') as f, pytest.raises(Exception):  # noqa: B017 (any refusal)
        list(make_reader(f).iter_messages())
    cut: list[Exception] = []
    kept = list(read_messages(killed, cut.append))
    assert len(cut) == 1, 'the killed file should end in an incomplete record or no footer'
    with open(killed, 'rb') as f:
        streamed = 0
        with pytest.raises(Exception):  # noqa: B017 (the library stops at the cut)
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                streamed += 1
    assert streamed == len(kept)
    true_kept = [header_stamp_ns(m.data) for c, _, m in kept if c.topic == '/true_state']
    assert len(true_kept) > 500
    assert np.all(np.diff(true_kept) == DT_NS), 'gap in the killed recording'
    # killed at the moment the other one got SIGINT: at most the chunk in progress
    # (<= 0.5 s) is lost, plus slack for the other's shutdown
    assert true_kept[-1] >= true_clean[-1] - 1_500_000_000
