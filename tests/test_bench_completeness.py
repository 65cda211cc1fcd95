"""The bench's checks: a lockstep recording holds every step, the graph's lateness beside the
bare ring's."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from pendubot_lab.bench.completeness import (
    END_SLACK,
    check_recording,
    sequence_gaps,
    stamp_gaps,
)
from pendubot_lab.bench.realtime import beside_ring
from pendubot_lab.recording.bag_writer import McapRecordWriter
from pendubot_msgs_py.wire import (
    encode_controller_state,
    encode_encoders,
    encode_joint_states,
    encode_voltage,
)

pytestmark = pytest.mark.unit

MS = 1_000_000
PERIOD = 2 * MS
TOPICS = ('encoders', 'joint_states', 'motor_voltage', 'controller_state', 'true_state')


def message(topic: str, stamp: int) -> bytes:
    x = (0.1, 0.0, 0.2, 0.0)
    if topic == 'encoders':
        return encode_encoders(stamp, (0.1, 0.2), 0.5)
    if topic == 'motor_voltage':
        return encode_voltage(0.5)
    if topic == 'controller_state':
        return encode_controller_state(stamp, 'balance', 'conditional', 0.5, 0.5, 0.0,
                                       {'sigma': 0.0, 'zeta': math.nan})
    return encode_joint_states(stamp, x)


def write_recording(path: Path, steps: range, skip: set[tuple[str, int]] = frozenset()
                    ) -> None:
    """Every topic's message of every step in ``steps``, but those in ``skip``
    ((topic, step)), in the order a lockstep step publishes them."""
    types = {'motor_voltage': 'std_msgs/msg/Float64',
             'controller_state': 'diagnostic_msgs/msg/DiagnosticStatus'}
    with McapRecordWriter(path) as writer:
        channels = {t: writer.add_channel(f'/{t}', types.get(t, 'sensor_msgs/msg/JointState'))
                    for t in TOPICS}
        for k in steps:
            stamp = k * PERIOD
            for topic in ('encoders', 'true_state', 'joint_states', 'motor_voltage',
                          'controller_state'):
                if (topic, k) not in skip:  # the publisher numbers every message it sends
                    writer.write(channels[topic], message(topic, stamp), stamp, stamp, k + 1)


def test_stamp_gaps_count_the_steps_missing() -> None:
    assert stamp_gaps([0, 2, 4, 6], 2) == 0
    assert stamp_gaps([0, 2, 8], 2) == 2
    assert stamp_gaps([0, 2, 2, 4], 2) == 1  # a repeat is a gap too
    assert sequence_gaps([1, 2, 3, 6, 7]) == 2
    assert sequence_gaps([4, 5, 1, 2]) == 0  # a new publisher starts again at 1
    assert sequence_gaps([0, 0, 0]) == 0     # none known


def test_a_recording_from_its_join_to_its_stop_is_complete(tmp_path: Path) -> None:
    # joined at step 5; stopped after the last step's estimate, before its command
    write_recording(tmp_path / 'run.mcap', range(5, 40),
                    {('motor_voltage', 39), ('controller_state', 39)})
    check = check_recording(tmp_path / 'run.mcap', PERIOD)
    assert check['complete'], check['problems']
    assert check['steps'] == 35 and check['first_ns'] == 5 * PERIOD
    assert check['counts']['motor_voltage'] == 34


def test_a_step_missing_on_one_topic_is_found(tmp_path: Path) -> None:
    write_recording(tmp_path / 'run.mcap', range(0, 40), {('joint_states', 17)})
    check = check_recording(tmp_path / 'run.mcap', PERIOD)
    assert not check['complete']
    assert check['problems'] == ['joint_states: 1 steps missing',
                                 'joint_states: 1 messages missing (sequence numbers)']


def test_commands_missing_in_the_middle_are_found(tmp_path: Path) -> None:
    write_recording(tmp_path / 'run.mcap', range(0, 40),
                    {('motor_voltage', k) for k in range(10, 14)})
    check = check_recording(tmp_path / 'run.mcap', PERIOD)
    assert check['problems'] == ['motor_voltage: 4 messages missing (sequence numbers)']


def test_a_ragged_end_of_a_batch_or_less_is_complete_and_more_is_not(tmp_path: Path) -> None:
    # stopped while the observer's and the controller's last batches were on their way
    late = {'joint_states', 'motor_voltage', 'controller_state'}
    write_recording(tmp_path / 'a.mcap', range(0, 60), {(t, k) for t in late
                                                         for k in range(60 - END_SLACK, 60)})
    assert check_recording(tmp_path / 'a.mcap', PERIOD)['complete']
    write_recording(tmp_path / 'b.mcap', range(0, 60), {(t, k) for t in late
                                                         for k in range(59 - END_SLACK, 60)})
    check = check_recording(tmp_path / 'b.mcap', PERIOD)
    assert f'joint_states: {59 - END_SLACK} messages for 60 steps' in check['problems']


def test_topics_that_begin_at_different_steps_are_found(tmp_path: Path) -> None:
    write_recording(tmp_path / 'run.mcap', range(0, 40),
                    {('true_state', 0), ('true_state', 1)})
    check = check_recording(tmp_path / 'run.mcap', PERIOD)
    assert not check['complete']
    assert any('begin at different steps' in p for p in check['problems']), check['problems']


def run(late_percent: float) -> dict:
    return {'completed': True, 'late_share': late_percent / 100}


def test_the_graph_beside_the_ring_within_the_factor_or_the_margin() -> None:
    # 1.3 times the ring's median at most ...
    row = beside_ring([run(0.9), run(1.0), run(5.0)], [run(0.8), run(1.0), run(0.5)])
    assert row['beside_ring'] == 'yes' and row['late_to_ring'] == pytest.approx(1.0 / 0.8)
    assert row['ring_late_percent'] == pytest.approx(0.8)
    assert row['late_repeats'] == '0.90/0.80, 1.00/1.00, 5.00/0.50'
    assert beside_ring([run(1.2)], [run(0.8)])['beside_ring'] == 'no'  # 1.5 times, +0.4
    # ... or 0.2 points above it where the ring is near 0
    assert beside_ring([run(0.15)], [run(0.0)])['beside_ring'] == 'yes'
    assert beside_ring([run(0.25)], [run(0.0)])['beside_ring'] == 'no'
    assert beside_ring([run(0.48)], [run(0.10)])['beside_ring'] == 'no'
    assert beside_ring([run(3.0)], [run(2.0)])['beside_ring'] == 'no'
    # a failed run is left out of the medians and shown as nan
    failed = beside_ring([run(0.1), {'completed': False}], [run(0.1), run(0.1)])
    assert failed['beside_ring'] == 'yes' and 'nan/0.10' in failed['late_repeats']
