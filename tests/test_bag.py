"""Recordings as rosbag2 bag directories, read back with the independent ``rosbags`` library.

Offline: a `BagWriter` directory opens with rosbags' rosbag2 reader; metadata version 9,
ROS_DISTRO, per-topic QoS and type hashes (checked against rosbags' own RIHS01 hash of the
type), and every message rosbags reads equals the one written. On the graph: a lockstep
recording, read with rosbags and its own CDR deserializer, equals the in-process loop
(which the lockstep graph equals bit for bit), with simulated-time log times.
"""

from __future__ import annotations

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticStatus
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
import yaml

from pendubot_lab.loop.closed_loop import simulate
from pendubot_lab.recording.bag import csv_path_for, recording_files
from pendubot_lab.recording.bag_writer import BagWriter
from pendubot_lab.recording.reading import read_messages, sample_table
from pendubot_lab.studies.case_recording import run_on_graph
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_msgs_py.controller_state import make_controller_state, parse_controller_state
from pendubot_msgs_py.qos import LOOP_QOS, RECORD_QOS
from pendubot_msgs_py.wire import encode_encoders, encode_joint_states, encode_voltage

from testkit.rig import TYPES, domain_id

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
DT_NS = 2_000_000


def check_qos(text: str, profile: QoSProfile, connection_qos) -> None:
    """The offered QoS text names the profile, and rosbags parses it the same way."""
    item = yaml.safe_load(text)[0]
    assert (item['history'], item['depth'], item['reliability'], item['durability']) == (
        'keep_last', profile.depth, 'reliable', 'volatile')
    q = connection_qos[0]
    assert (q.history, q.depth, q.reliability, q.durability) == (
        QosHistory.KEEP_LAST, profile.depth, QosReliability.RELIABLE, QosDurability.VOLATILE)


def test_bag_directory_opens_with_rosbags_and_every_message_equals_the_written_one(
        tmp_path: Path) -> None:
    bag = tmp_path / 'offline'
    writer = BagWriter(bag, metadata={'case': 'offline'})
    true = writer.add_channel('/true_state', 'sensor_msgs/msg/JointState', [RECORD_QOS])
    volt = writer.add_channel('/motor_voltage', 'std_msgs/msg/Float64', [LOOP_QOS])
    state = writer.add_channel('/controller_state', 'diagnostic_msgs/msg/DiagnosticStatus',
                               [RECORD_QOS])
    written: dict[str, list[bytes]] = {'/true_state': [], '/motor_voltage': [],
                                       '/controller_state': []}
    for k in range(40):
        t = k * DT_NS
        for channel, topic, data in (
                (true, '/true_state',
                 encode_joint_states(t, (0.1 * k, 1.0, -0.2 * k, 2.5e-3 * k))),
                (volt, '/motor_voltage', encode_voltage(0.25 * k - 3.0)),
                (state, '/controller_state', serialize_message(make_controller_state(
                    t, 'balance', 'conditional', 0.1 * k, 0.1 * k - 1.6, -1.6, 0.01, 0.0)))):
            # the bytes the lab's nodes publish (wire for the sim's and the controller's
            # loop messages, rclpy's serializer for controller_state)
            writer.write(channel, data, t)
            written[topic].append(data)
    writer.close()
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'offline_0.mcap']
    assert recording_files(bag) == [bag / 'offline_0.mcap']
    assert csv_path_for(bag) == tmp_path / 'offline.csv'
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy' and info['custom_data'] == {'case': 'offline'}
    assert info['duration']['nanoseconds'] == 39 * DT_NS

    read: dict[str, list[bytes]] = {topic: [] for topic in written}
    with Reader(bag) as reader:
        assert reader.message_count == 120 and reader.duration == 39 * DT_NS + 1
        assert reader.ros_distro == 'jazzy'
        by_topic = {c.topic: c for c in reader.connections}
        for topic, profile in (('/true_state', RECORD_QOS), ('/motor_voltage', LOOP_QOS)):
            connection = by_topic[topic]
            assert connection.digest == TYPESTORE.hash_rihs01(connection.msgtype)
            assert connection.msgtype == TYPES[topic]
            text = next(t['topic_metadata']['offered_qos_profiles']
                        for t in info['topics_with_message_count']
                        if t['topic_metadata']['name'] == topic)
            check_qos(text, profile, connection.ext.offered_qos_profiles)
        for connection, log_time, raw in reader.messages():
            read[connection.topic].append(bytes(raw))
            decoded = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == '/true_state':
                assert log_time == decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
    assert read == written
    # The MCAP file alone carries the rosbag2 metadata too (channels, ROS_DISTRO record).
    with open(bag / 'offline_0.mcap', 'rb') as f:
        mcap = make_reader(f)
        summary = mcap.get_summary()
        records = {m.name: m.metadata for m in mcap.iter_metadata()}
    assert records['rosbag2'] == {'ROS_DISTRO': 'jazzy'}
    for channel in summary.channels.values():
        assert channel.metadata['topic_type_hash'] == TYPESTORE.hash_rihs01(TYPES[channel.topic])
        assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] in (10, 2000)
    # What our own reader gets from the directory is the same.
    ours = [(c.topic, bytes(m.data)) for c, _, m in read_messages(bag)]
    assert [d for t, d in ours if t == '/true_state'] == written['/true_state']


def test_bag_directory_without_metadata_still_reads(tmp_path: Path) -> None:
    """A recorder killed before close leaves no final metadata.yaml; the .mcap still reads."""
    bag = tmp_path / 'killed'
    writer = BagWriter(bag, flush_interval=0.0)
    enc = writer.add_channel('/encoders', 'sensor_msgs/msg/JointState')
    for k in range(5):
        writer.write(enc, encode_encoders(k * DT_NS, (0.0, 0.1 * k), 0.0), k * DT_NS)
    writer.flush()
    (bag / 'metadata.yaml').unlink()
    got = [deserialize_message(m.data, JointState).position[1]
           for _, _, m in read_messages(bag, lambda err: None)]
    assert got == [0.1 * k for k in range(5)]
    writer.close()


@pytest.mark.graph
def test_lockstep_bag_read_by_rosbags_equals_the_in_process_loop(tmp_path: Path) -> None:
    case, seconds = THESIS_CASES[3], 2.0
    bag = tmp_path / case.key
    # as the experiment records: a recording with a gap (a recorder starved of CPU for over
    # a second on a loaded machine) is discarded and made again
    run_on_graph(case, seconds, bag, domain_id(), timeout=90.0)
    ref = simulate(case.loop_config(seconds))
    n = len(ref.t)
    true: list = []
    states: list[dict] = []
    estimates: dict[int, np.ndarray] = {}
    with Reader(bag) as reader:
        assert reader.ros_distro == 'jazzy'
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        for c in reader.connections:
            assert c.digest == TYPESTORE.hash_rihs01(c.msgtype), c.topic
            assert c.ext.offered_qos_profiles, f'{c.topic}: no offered QoS'
        for connection, log_time, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            if connection.msgtype == 'sensor_msgs/msg/JointState':
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                assert log_time == stamp, f'{connection.topic}: log time is not sample time'
            if connection.topic == '/true_state':
                true.append((stamp, np.array(msg.position), np.array(msg.velocity)))
            elif connection.topic == '/joint_states':
                estimates[stamp] = np.array([msg.position[0], msg.velocity[0],
                                             msg.position[1], msg.velocity[1]])
            elif connection.topic == '/controller_state':
                # rosbags decoded it; rclpy's parser reads the same bytes
                states.append(parse_controller_state(deserialize_message(bytes(raw),
                                                                         DiagnosticStatus)))
                assert msg.message == states[-1]['phase']
    assert len(true) >= n and len(states) >= n
    stamps = np.array([s for s, _, _ in true[:n]])
    np.testing.assert_array_equal(stamps, np.arange(n) * DT_NS)
    x = np.array([[p[0], v[0], p[1], v[1]] for _, p, v in true[:n]])
    assert np.max(np.abs(x - ref.x)) <= 1e-9
    voltages = np.array([s['voltage'] for s in states[:n]])
    assert np.max(np.abs(voltages - ref.voltage)) <= 1e-9
    assert [s['stamp_ns'] for s in states[:n]] == list(stamps)
    for k, stamp in enumerate(stamps):
        if stamp in estimates:
            assert np.max(np.abs(estimates[stamp] - ref.xhat[k])) <= 1e-9
    assert len(estimates) > n // 2
    # log times are simulated time: every sample is logged at its stamp (above), and the
    # recording starts at step 0's time, 0 (a wall-clock log would start near the epoch's
    # now); it ends where the graph was stopped, a little after the recorder had its
    # seconds (longer on a loaded machine, so no upper bound)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['duration']['nanoseconds'] >= (n - 1) * DT_NS
    assert info['custom_data']['key'] == case.key
    table = sample_table(bag, duration=seconds)
    np.testing.assert_array_equal(table['q1'], x[:, 0])
