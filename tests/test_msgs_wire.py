"""The serialized message path (pendubot_msgs_py.wire) against rclpy's own serializer.

What the lab nodes publish must be the messages ``conversions.make_*`` builds, read back
by rclpy; what they accept must be what ``conversions.parse_*`` accepts, with the same
values, for any bytes.
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from test_fuzz_handlers import joint_states, set_stamp

from pendubot_msgs_py import wire
from pendubot_msgs_py.conversions import (
    make_encoders,
    make_joint_states,
    parse_encoders,
    parse_joint_states,
    parse_voltage,
)
from pendubot_msgs_py.stamps import MAX_STAMP_NS, ns_to_stamp
from pendubot_msgs_py.validation import MessageError

stamps = st.integers(0, MAX_STAMP_NS)
floats = st.floats(allow_nan=False, allow_infinity=False, width=64)
WIRE = settings(max_examples=300, deadline=None)


def same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def fields(msg: JointState) -> tuple:
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
            list(msg.name), list(msg.position), list(msg.velocity), list(msg.effort))


@WIRE
@given(stamps, floats, floats, floats)
def test_encoders_bytes_are_the_message_make_encoders_builds(stamp_ns: int, q1: float,
                                                            q2: float, volts: float) -> None:
    data = wire.encode_encoders(stamp_ns, (q1, q2), volts)
    assert fields(deserialize_message(data, JointState)) == fields(
        make_encoders(stamp_ns, (q1, q2), volts))


@WIRE
@given(stamps, st.tuples(floats, floats, floats, floats))
def test_joint_states_bytes_are_the_message_make_joint_states_builds(stamp_ns: int,
                                                                     x: tuple) -> None:
    data = wire.encode_joint_states(stamp_ns, x)
    assert fields(deserialize_message(data, JointState)) == fields(make_joint_states(stamp_ns, x))


@WIRE
@given(floats, stamps)
def test_voltage_and_clock_bytes_are_the_messages(volts: float, stamp_ns: int) -> None:
    assert deserialize_message(wire.encode_voltage(volts), Float64).data == volts
    clock = deserialize_message(wire.encode_clock(stamp_ns), Clock).clock
    assert (clock.sec, clock.nanosec) == (ns_to_stamp(stamp_ns).sec, ns_to_stamp(stamp_ns).nanosec)


@pytest.mark.parametrize('encode', [
    lambda t: wire.encode_encoders(t, (0.0, 0.0), 0.0),
    lambda t: wire.encode_joint_states(t, (0.0, 0.0, 0.0, 0.0)),
    wire.encode_clock,
])
@pytest.mark.parametrize('stamp_ns', [-1, MAX_STAMP_NS + 1])
def test_a_stamp_a_time_message_cannot_carry_is_refused(encode, stamp_ns: int) -> None:
    with pytest.raises(MessageError, match='outside'):
        encode(stamp_ns)


def test_a_float_stamp_is_refused() -> None:
    with pytest.raises(TypeError):
        wire.encode_clock(1.5e9)


def outcome(parse, *args) -> tuple:
    """('ok', value) or ('refused', None) of a parse; anything else escapes."""
    try:
        return 'ok', parse(*args)
    except MessageError:
        return 'refused', None


def flat(value: object) -> list:
    """A parse result as a flat list of numbers (arrays and tuples opened)."""
    if isinstance(value, (int, float)):
        return [value]
    return [v for item in value for v in flat(item)]


@pytest.mark.parametrize('decode, parse, encoders', [
    (wire.decode_encoders, parse_encoders, True),
    (wire.decode_joint_states, parse_joint_states, False),
])
def test_decoding_bytes_agrees_with_parsing_the_message(decode, parse, encoders: bool) -> None:
    @settings(max_examples=400, deadline=None)
    @given(joint_states(encoders=encoders), st.integers(0, 10**12))
    def agrees(drawn: tuple, last_ns: int) -> None:
        kind, msg = drawn
        set_stamp(msg, kind, last_ns)
        got, want = outcome(decode, serialize_message(msg)), outcome(parse, msg)
        assert got[0] == want[0]
        if want[0] == 'ok':
            assert all(same(float(a), float(b))
                       for a, b in zip(flat(got[1]), flat(want[1]), strict=True))
    agrees()


@WIRE
@given(st.floats(width=64))
def test_decode_voltage_agrees_with_parse_voltage(volts: float) -> None:
    msg = Float64(data=volts)
    got = outcome(wire.decode_voltage, serialize_message(msg))
    want = outcome(parse_voltage, msg)
    assert got[0] == want[0] and (want[0] == 'refused' or same(got[1], want[1]))


@WIRE
@given(st.binary(max_size=200))
def test_bytes_that_are_no_message_are_refused_with_a_reason(data: bytes) -> None:
    for decode in (wire.decode_encoders, wire.decode_joint_states, wire.decode_voltage):
        outcome(decode, data)  # accepted or MessageError; nothing else escapes
    with pytest.raises(MessageError, match='no JointState'):
        wire.decode_encoders(b'\x00\x01\x00\x00\xff')


def test_the_lab_layout_is_read_without_rclpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The nodes' own bytes, and rclpy's serialization of the same messages, take the
    direct path (the deserializer is not called)."""
    def fail(*_args: object) -> None:
        raise AssertionError('deserializer called')
    messages = {
        wire.decode_encoders: make_encoders(123_456_789_012, (0.25, -1.5), 2.5),
        wire.decode_joint_states: make_joint_states(7, (0.25, 1.0, -1.5, -2.0)),
        wire.decode_voltage: Float64(data=-1.6),
    }
    wanted = {wire.decode_encoders: (123_456_789_012, (0.25, -1.5), 2.5),
              wire.decode_joint_states: (7, (0.25, 1.0, -1.5, -2.0)),
              wire.decode_voltage: -1.6}
    monkeypatch.setattr(wire, 'deserialize_message', fail)
    for decode, msg in messages.items():
        assert decode(serialize_message(msg)) == wanted[decode]
    assert wire.decode_encoders(wire.encode_encoders(5, (0.25, -1.5), 2.5)) == (
        5, (0.25, -1.5), 2.5)
    assert wire.decode_joint_states(wire.encode_joint_states(5, (1.0, 2.0, 3.0, 4.0))) == (
        5, (1.0, 2.0, 3.0, 4.0))
    assert wire.decode_voltage(wire.encode_voltage(0.5)) == 0.5
