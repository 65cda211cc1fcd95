"""/diagnostics as serialized bytes: what rclpy serializes for the same DiagnosticArray."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from pendubot_msgs_py.wire import encode_diagnostics

pytestmark = pytest.mark.unit

ITEMS = [[], [('a', '')], [('step', '12345'), ('q1', '0.123'), ('note', 'né, ok')]] + [
    [('k', 'v' * n)] * 2 for n in range(6)]  # every length of the last string mod 4


@pytest.mark.parametrize('items', ITEMS)
@pytest.mark.parametrize('name, message, hardware_id', [
    ('pendubot_sim: loop', 'running', 'pendubot:/'), ('', '', ''),
    ('pendubot_controller: supervisor', 'balance: falls +1', 'pendubot:/rig2')])
def test_the_bytes_are_the_array_rclpy_serializes(items, name, message, hardware_id) -> None:
    data = encode_diagnostics(1_500_000_123, DiagnosticStatus.WARN, name, message, hardware_id,
                              items)
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in items])
    array = DiagnosticArray(status=[status])
    array.header.stamp.sec, array.header.stamp.nanosec = 1, 500_000_123
    assert len(data) == len(serialize_message(array))
    assert deserialize_message(data, DiagnosticArray) == array


def test_a_text_is_kept_up_to_its_first_nul_as_rclpy_keeps_it() -> None:
    data = encode_diagnostics(0, DiagnosticStatus.OK, 'n', 'a\x00b', '', [('k', 'v\x00w')])
    status = deserialize_message(data, DiagnosticArray).status[0]
    assert status.message == 'a' and status.values[0].value == 'v'
