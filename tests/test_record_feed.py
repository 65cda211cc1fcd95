"""The record feed's bytes: rclpy's serialization of the same UInt8MultiArray, read back."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import UInt8MultiArray

from pendubot_msgs_py.record_feed import decode_feed, encode_feed, encode_record
from pendubot_msgs_py.validation import MessageError
from pendubot_msgs_py.wire import encode_encoders, encode_voltage

pytestmark = pytest.mark.unit

RECORDS = [('encoders', encode_encoders(2_000_000, (0.1, -0.2), 0.5), 2, 1_797_000_000, 2_000_000),
           ('motor_voltage', encode_voltage(-1.25), 7, 1_797_000_001, 2_000_000),
           ('controller_state', b'\x00\x01\x00\x00abc', 1, 5, -1)]


def test_a_feed_is_the_uint8_multi_array_rclpy_serializes() -> None:
    records = [encode_record(*r) for r in RECORDS]
    data = encode_feed(records)
    assert data == serialize_message(UInt8MultiArray(data=b''.join(records)))
    assert bytes(deserialize_message(data, UInt8MultiArray).data) == b''.join(records)


def test_its_records_come_back_in_order() -> None:
    assert list(decode_feed(encode_feed([encode_record(*r) for r in RECORDS]))) == RECORDS
    assert list(decode_feed(encode_feed([]))) == []


def test_padding_the_middleware_counts_in_the_options_is_ignored() -> None:
    data = encode_feed([encode_record(*RECORDS[1])])
    padded = data[:2] + b'\x00\x03' + data[4:] + b'\x00\x00\x00'
    assert list(decode_feed(padded)) == [RECORDS[1]]


@pytest.mark.parametrize('bad', [
    b'', b'\x00\x01\x00\x00',                               # no feed at all
    b'\x01\x00\x00\x00' + bytes(12),                        # big endian
    encode_feed([encode_record(*RECORDS[0])])[:-3],          # a record cut short
    encode_feed([encode_record(*RECORDS[0])]) + bytes(8),    # longer than it says
])
def test_bytes_that_are_no_feed_are_refused(bad: bytes) -> None:
    with pytest.raises(MessageError, match='record_feed'):
        list(decode_feed(bad))
