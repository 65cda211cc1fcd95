"""Late real-time answers put down to their cause, from a recording's publish times."""

from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from pendubot_lab.bench.lateness import cause_summary, lateness_by_cause
from pendubot_lab.recording.bag_writer import McapRecordWriter
from pendubot_msgs_py.wire import encode_encoders, encode_joint_states

MS = 1_000_000
PERIOD = 2 * MS


def write_run(path: Path, steps: list[tuple[int, int, int]]) -> None:
    """One sample per entry: (encoders publish, observer part, controller part) [ns]."""
    with McapRecordWriter(path) as writer:
        enc = writer.add_channel('/encoders', 'sensor_msgs/msg/JointState')
        est = writer.add_channel('/joint_states', 'sensor_msgs/msg/JointState')
        cmd = writer.add_channel('/motor_voltage', 'std_msgs/msg/Float64')
        for k, (published, observer, controller) in enumerate(steps):
            stamp = k * PERIOD
            writer.write(enc, encode_encoders(stamp, (0.0, 0.0), 0.0), published, published)
            writer.write(est, encode_joint_states(stamp, (0.0, 0.0, 0.0, 0.0)),
                         published + observer, published + observer)
            at = published + observer + controller
            writer.write(cmd, serialize_message(Float64(data=0.0)), at, at)


def test_each_late_answer_is_put_down_to_the_part_that_took_longest(tmp_path: Path) -> None:
    on_time = (MS // 4, MS // 4)
    steps = [(k * PERIOD, *on_time) for k in range(10)]
    steps[2] = (steps[2][0], MS // 4, 3 * MS)      # the controller takes 3 ms
    steps[5] = (steps[5][0], 4 * MS, MS // 4)      # the observer takes 4 ms
    steps[8] = (steps[8][0], MS // 4, MS // 4)
    steps[9] = (steps[8][0] + MS // 10, *on_time)  # the sim ticks again 0.1 ms later
    path = tmp_path / 'run.mcap'
    write_run(path, steps)
    result = lateness_by_cause(path, PERIOD)
    assert result['samples'] == 9 and result['late'] == 3
    assert {name: c['count'] for name, c in result['by_cause'].items()} == {
        'controller': 1, 'observer': 1, 'sim': 1}
    assert result['by_cause']['observer']['worst_ms'] == 4.25
    assert result['by_cause']['observer']['worst_at_s'] == 5 * PERIOD * 1e-9
    assert result['worst'][0] == (5 * PERIOD * 1e-9, 'observer', 4.25)
    assert cause_summary(result).startswith('3 of 9: ')
    write_run(path, [(k * PERIOD, *on_time) for k in range(5)])
    assert cause_summary(lateness_by_cause(path, PERIOD)) == 'none late of 4'
