"""The serialized message path (pendubot_msgs_py.wire) against rclpy's own serializer.

What the lab nodes publish must be the messages ``conversions.make_*`` builds, read back
by rclpy; what they accept must be what ``conversions.parse_*`` accepts, with the same
values, for any bytes.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from pendubot_msgs_py import wire
from pendubot_msgs_py.controller_state import make_controller_state, parse_controller_state
from pendubot_msgs_py.conversions import (
    make_encoders,
    make_joint_states,
    parse_encoders,
    parse_joint_states,
    parse_voltage,
)
from pendubot_msgs_py.stamps import MAX_STAMP_NS, ns_to_stamp
from pendubot_msgs_py.validation import MessageError

from testkit.strategies import joint_states, set_stamp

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


# ----------------------------------------------------------------------- controller_state
def padding_offsets(data: bytes) -> list[int]:
    """Offsets of the padding bytes in a little-endian CDR ``DiagnosticStatus``, found by
    walking its fields (level, three strings, the KeyValue count and strings)."""
    offsets, pos = [], len(wire.CDR_LE) + 1  # after the header and the level byte

    def align() -> None:
        nonlocal pos
        while (pos - len(wire.CDR_LE)) % 4:
            offsets.append(pos)
            pos += 1

    def string() -> None:
        nonlocal pos
        align()
        pos += 4 + int.from_bytes(data[pos:pos + 4], 'little')
        assert pos <= len(data), 'a string beyond the end'

    for _ in range(3):
        string()
    align()
    count = int.from_bytes(data[pos:pos + 4], 'little')
    pos += 4
    for _ in range(2 * count):
        string()
    assert pos == len(data)
    return offsets


def same_message_bytes(ours: bytes, msg: DiagnosticStatus) -> None:
    """``ours`` is rclpy's serialization of ``msg`` byte for byte, padding apart (rclpy's
    padding bytes are whatever its buffer held; ours are zeros)."""
    theirs = bytearray(serialize_message(msg))
    padding = padding_offsets(bytes(theirs))
    assert padding_offsets(ours) == padding
    for i in padding:
        theirs[i] = 0
    assert ours == bytes(theirs)


def the_message(stamp_ns: int, phase: str, mode: str, numbers: tuple, state: dict,
                name: str, level: bytes) -> DiagnosticStatus:
    """The ``controller_state`` message built as an rclpy object, field by field."""
    values = [('stamp_ns', str(stamp_ns)), ('phase', phase), ('mode', mode),
              *zip(('u_law', 'voltage', 'disturbance'), map(repr, numbers), strict=True),
              *((key, repr(value)) for key, value in state.items())]
    return DiagnosticStatus(level=level, name=name, message=phase, hardware_id='',
                            values=[KeyValue(key=k, value=v) for k, v in values])


any_floats = st.floats(width=64)
texts = st.text(max_size=40) | st.sampled_from(['', 'balance', 'swing_up', 'a\x00b', '\u00e9',
                                                  'x' * 1000])


@settings(max_examples=400, deadline=None)
@given(stamps | st.integers(MAX_STAMP_NS, 10**30), texts, texts,
       st.tuples(any_floats, any_floats, any_floats),
       st.dictionaries(texts, any_floats, max_size=6), texts,
       st.binary(min_size=1, max_size=1))
def test_controller_state_bytes_are_what_rclpy_serializes(
        stamp_ns: int, phase: str, mode: str, numbers: tuple, state: dict, name: str,
        level: bytes) -> None:
    data = wire.encode_controller_state(stamp_ns, phase, mode, *numbers, state, name=name,
                                        level=level)
    same_message_bytes(data, the_message(stamp_ns, phase, mode, numbers, state, name, level))


@pytest.mark.parametrize('sigma, zeta', [(0.125, math.nan), (math.nan, -1e-300),
                                         (math.inf, -math.inf)])
def test_controller_state_bytes_with_sigma_and_zeta_are_todays_message(sigma: float,
                                                                       zeta: float) -> None:
    args = (2**40 + 7, 'balance', 'conditional', 0.1 + 0.2, 1.0 / 3.0, -1.6)
    data = wire.encode_controller_state(*args, {'sigma': sigma, 'zeta': zeta})
    msg = make_controller_state(*args, sigma, zeta)
    same_message_bytes(data, msg)
    state = parse_controller_state(deserialize_message(data, DiagnosticStatus))
    assert state['stamp_ns'] == 2**40 + 7 and state['voltage'] == 1.0 / 3.0
    assert same(state['sigma'], sigma) and same(state['zeta'], zeta)
    assert state['name'] == 'pendubot_controller' and state['level'] == DiagnosticStatus.OK


@pytest.mark.parametrize('kw, error', [
    ({'stamp_ns': -1}, MessageError), ({'stamp_ns': 1.5}, TypeError),
    ({'level': b''}, ValueError), ({'level': 0}, ValueError),
    ({'u_law': 'fast'}, ValueError),
])
def test_a_controller_state_no_message_can_carry_is_refused(kw: dict, error: type) -> None:
    args = {'stamp_ns': 0, 'phase': 'balance', 'mode': 'none', 'u_law': 0.0,
            'voltage': 0.0, 'disturbance': 0.0, 'state': {}, **kw}
    with pytest.raises(error):
        wire.encode_controller_state(**args)


@WIRE
@given(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1), texts)
def test_header_bytes_are_what_rclpy_serializes(sec: int, nanosec: int, frame_id: str) -> None:
    msg = Header(frame_id=frame_id)
    msg.stamp.sec, msg.stamp.nanosec = sec, nanosec
    assert wire.encode_header(sec, nanosec, frame_id) == serialize_message(msg)
