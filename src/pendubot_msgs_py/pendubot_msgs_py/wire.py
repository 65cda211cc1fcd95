"""The loop messages as serialized bytes: the lab nodes' message path (docs/design.md).

The nodes of the loop take their input with raw subscriptions and publish serialized bytes,
so no Python message object is built or converted on the way: on this machine that is about
a third of a lockstep step through three processes (see the README's performance section).
On the wire nothing changes: the bytes are the CDR serialization of the same message types
(``sensor_msgs/JointState``, ``std_msgs/Float64``, ``rosgraph_msgs/Clock``,
``diagnostic_msgs/DiagnosticStatus`` for ``controller_state``), read by any ROS 2 node.

CDR (little endian, the encapsulation every ROS 2 middleware here writes) puts each value
at a multiple of its size counted from the end of the 4-byte encapsulation header. For the
layout the lab's nodes send (empty ``frame_id``, joint names ``JOINT_NAMES``, the arrays of
``conversions``) that fixes every offset, so one ``struct`` format reads or writes a whole
message. ``decode_*`` read such bytes directly and check what the ``conversions.parse_*``
functions check; anything else (another layout a JointState may take, a big-endian
sender, a value the checks refuse, bytes that are no message at all) goes through rclpy's
deserializer and the ``parse_*`` function, which accepts or refuses it with its reason. Both
ways give the same result for every input (tested).

Shapes and units are those of ``conversions``: ``encoders`` ``(stamp_ns, (q1, q2), V)``,
``joint_states`` and ``true_state`` ``(stamp_ns, (q1, q1dot, q2, q2dot))`` in ns, rad, rad/s,
V; plain floats, not arrays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import math
import operator
import struct

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .conversions import parse_encoders, parse_joint_states, parse_voltage
from .names import CONTROLLER_NODE, JOINT_NAMES
from .stamps import NS_PER_S, split_stamp_ns
from .validation import MessageError, check_stamp_ns

__all__ = [
    'encode_encoders', 'decode_encoders', 'encode_joint_states', 'decode_joint_states',
    'encode_voltage', 'decode_voltage', 'encode_clock', 'encode_header',
    'encode_controller_state', 'encode_diagnostics',
]

#: Encapsulation header: CDR, little endian, no options.
CDR_LE = b'\x00\x01\x00\x00'
_NAMES = tuple(name.encode() + b'\x00' for name in JOINT_NAMES)
# header.stamp (sec, nanosec); frame_id (length 1: the terminating NUL, padded to 4 bytes);
# name: count, then each string's length and bytes (with NUL), padded to 4 bytes.
_HEAD = (f'<4s iI I x3x I I{len(_NAMES[0])}s{-len(_NAMES[0]) % 4}x '
         f'I{len(_NAMES[1])}s{-len(_NAMES[1]) % 4}x ')
_HEAD_VALUES = (1, 2, len(_NAMES[0]), _NAMES[0], len(_NAMES[1]), _NAMES[1])
# The array layouts below assume the names end 8-aligned (offsets count after the header).
assert (struct.calcsize(_HEAD) - len(CDR_LE)) % 8 == 0
# Each double array: count (4 bytes), padding to the next multiple of 8 when not empty.
#: ``encoders``: position [q1, q2], velocity [], effort [V, 0].
_ENCODERS = struct.Struct(_HEAD + 'I4x 2d I I 2d')
#: ``joint_states``, ``true_state``: position [q1, q2], velocity [q1dot, q2dot], effort [].
_JOINT_STATES = struct.Struct(_HEAD + 'I4x 2d I4x 2d I')
_FLOAT64 = struct.Struct('<4s d')
_CLOCK = struct.Struct('<4s iI')


def _deserialize(data: bytes, msg_type: type, what: str) -> object:
    try:
        return deserialize_message(data, msg_type)
    except RuntimeError as err:  # rclpy's RMWError: not a serialized message of this type
        raise MessageError(f'{what}: {len(data)} bytes that are no {msg_type.__name__} '
                           f'message ({err})') from None


def encode_encoders(stamp_ns: int, positions: tuple[float, float],
                    applied_voltage: float) -> bytes:
    """Serialized ``encoders`` message: as ``conversions.make_encoders``.

    ``stamp_ns``: sample time [ns, integer >= 0]; ``positions``: quantised ``(q1, q2)`` [rad];
    ``applied_voltage``: voltage applied over the interval that ended at this sample [V].
    """
    sec, nanosec = split_stamp_ns(stamp_ns)
    q1, q2 = positions
    return _ENCODERS.pack(CDR_LE, sec, nanosec, *_HEAD_VALUES, 2, q1, q2, 0, 2,
                          applied_voltage, 0.0)


def decode_encoders(data: bytes) -> tuple[int, tuple[float, float], float]:
    """``(stamp_ns, (q1, q2), applied_voltage)`` of serialized ``encoders`` bytes.

    Raises ``MessageError`` with the reason for bytes the interface refuses.
    """
    if len(data) >= _ENCODERS.size:
        (head, sec, nanosec, *names, n_pos, q1, q2, n_vel, n_eff, volts, _) = \
            _ENCODERS.unpack_from(data)
        if (head == CDR_LE and tuple(names) == _HEAD_VALUES and n_pos == 2 and n_vel == 0
                and n_eff == 2 and sec >= 0 and nanosec < NS_PER_S and math.isfinite(q1)
                and math.isfinite(q2) and math.isfinite(volts)):
            return sec * NS_PER_S + nanosec, (q1, q2), volts
    stamp_ns, q, volts = parse_encoders(_deserialize(data, JointState, 'encoders'))
    return stamp_ns, (float(q[0]), float(q[1])), volts


def encode_joint_states(stamp_ns: int, x: tuple[float, float, float, float]) -> bytes:
    """Serialized ``joint_states`` (or ``true_state``) message: as ``make_joint_states``.

    ``x``: ``(q1, q1dot, q2, q2dot)`` [rad, rad/s] (any sequence of 4 floats).
    """
    sec, nanosec = split_stamp_ns(stamp_ns)
    q1, q1dot, q2, q2dot = x
    return _JOINT_STATES.pack(CDR_LE, sec, nanosec, *_HEAD_VALUES, 2, q1, q2, 2, q1dot, q2dot,
                              0)


def decode_joint_states(data: bytes, what: str = 'joint_states'
                        ) -> tuple[int, tuple[float, float, float, float]]:
    """``(stamp_ns, (q1, q1dot, q2, q2dot))`` of serialized ``joint_states`` bytes.

    ``what`` names the topic in error messages. Raises ``MessageError`` with the reason.
    """
    if len(data) >= _JOINT_STATES.size:
        (head, sec, nanosec, *names, n_pos, q1, q2, n_vel, w1, w2, n_eff) = \
            _JOINT_STATES.unpack_from(data)
        if (head == CDR_LE and tuple(names) == _HEAD_VALUES and n_pos == 2 and n_vel == 2
                and n_eff == 0 and sec >= 0 and nanosec < NS_PER_S and math.isfinite(q1)
                and math.isfinite(q2) and math.isfinite(w1) and math.isfinite(w2)):
            return sec * NS_PER_S + nanosec, (q1, w1, q2, w2)
    stamp_ns, x = parse_joint_states(_deserialize(data, JointState, what), what)
    return stamp_ns, (float(x[0]), float(x[1]), float(x[2]), float(x[3]))


def encode_voltage(voltage: float) -> bytes:
    """Serialized ``motor_voltage`` message carrying ``voltage`` [V]."""
    return _FLOAT64.pack(CDR_LE, voltage)


def decode_voltage(data: bytes) -> float:
    """The command [V] of serialized ``motor_voltage`` bytes; ``MessageError`` if refused."""
    if len(data) >= _FLOAT64.size:
        head, voltage = _FLOAT64.unpack_from(data)
        if head == CDR_LE and math.isfinite(voltage):
            return voltage
    return parse_voltage(_deserialize(data, Float64, 'motor_voltage'))


def encode_clock(stamp_ns: int) -> bytes:
    """Serialized ``/clock`` message for the time ``stamp_ns`` [ns, integer >= 0]."""
    sec, nanosec = split_stamp_ns(stamp_ns)
    return _CLOCK.pack(CDR_LE, sec, nanosec)


def header_stamp_ns(data: bytes) -> int:
    """Stamp [ns] of a serialised message that starts with a ``std_msgs/Header``."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * NS_PER_S + nanosec


# ----------------------------------------------------------------------- controller_state
# DiagnosticStatus: level (1 byte), 3 bytes of padding, the strings name, message and
# hardware_id, the KeyValue count (uint32), then key and value of each pair. A string is its
# length with the NUL (uint32, 4-aligned), its UTF-8 bytes and the NUL; what follows a string
# is again 4-aligned, so each string below carries the padding after it, and the message's
# last string has it cut off (rclpy's serializer ends the message with the NUL).
_U32 = struct.Struct('<I')
#: The NUL and the padding after a string of n bytes (without the NUL), by n % 4.
_PADDING = (b'\x00' * 4, b'\x00' * 3, b'\x00' * 2, b'\x00')
#: A string cached per text: keys, phases, modes, names (at most this many of them).
_MAX_CACHED_STRINGS = 256
_STRINGS: dict[str, bytes] = {}


def _string(text: str) -> bytes:
    """A CDR string with the padding after it. rclpy keeps a string up to its first NUL."""
    data = text.encode()
    if b'\x00' in data:
        data = data[:data.index(b'\x00')]
    return _U32.pack(len(data) + 1) + data + _PADDING[len(data) % 4]


def _cached(text: str) -> bytes:
    data = _STRINGS.get(text)
    if data is None:
        data = _string(text)
        if len(_STRINGS) < _MAX_CACHED_STRINGS:
            _STRINGS[text] = data
    return data


_TIME = struct.Struct('<iI')


def encode_header(sec: int, nanosec: int, frame_id: str) -> bytes:
    """Serialized ``std_msgs/Header`` (e.g. ``recorder_progress``): ``stamp`` (``sec`` int32,
    ``nanosec`` uint32; ``struct.error`` beyond those) and ``frame_id``."""
    frame = _string(frame_id)
    return CDR_LE + _TIME.pack(sec, nanosec) + frame[:4 + _U32.unpack_from(frame)[0]]


_HARDWARE_ID = _string('')
_STAMP_KEY, _PHASE_KEY, _MODE_KEY = map(_string, ('stamp_ns', 'phase', 'mode'))


#: Length prefix and padding of the short strings a float's ``repr`` gives, by length.
_PREFIXES = tuple(_U32.pack(n + 1) for n in range(32))
_PADDINGS = tuple(_PADDING[n % 4] for n in range(32))


def encode_controller_state(stamp_ns: int, phase: str, mode: str, u_law: float,
                            voltage: float, disturbance: float, state: Mapping[str, float],
                            name: str = CONTROLLER_NODE,
                            level: bytes = DiagnosticStatus.OK) -> bytes:
    """Serialized ``controller_state`` message (``pendubot_msgs_py.controller_state``).

    The bytes rclpy serializes for the ``DiagnosticStatus`` with ``level``, ``name``,
    ``message = phase``, an empty ``hardware_id`` and the values ``stamp_ns`` (decimal
    integer [ns]), ``phase``, ``mode``, ``u_law``, ``voltage``, ``disturbance`` [V], then one
    per item of ``state`` (law states, e.g. ``{'sigma': s, 'zeta': z}``), in its order; floats
    as ``repr``. ``level``: one byte (``DiagnosticStatus.OK``, ...). Padding bytes are zeros.
    Raises ``MessageError`` for a negative stamp, ``ValueError`` for a ``level`` that is not one
    byte, ``TypeError`` for a stamp that is no integer or a value that is no float.
    """
    stamp_ns = operator.index(stamp_ns)
    check_stamp_ns(stamp_ns, 'controller_state')
    if not (isinstance(level, bytes) and len(level) == 1):
        raise ValueError(f'controller_state level must be one byte, got {level!r}')
    phase_string = _cached(str(phase))
    parts = [CDR_LE, level, b'\x00\x00\x00', _cached(str(name)), phase_string, _HARDWARE_ID,
             _U32.pack(6 + len(state)), _STAMP_KEY, _string(str(stamp_ns)),
             _PHASE_KEY, phase_string, _MODE_KEY, _cached(str(mode))]
    for key, value in (('u_law', u_law), ('voltage', voltage), ('disturbance', disturbance),
                       *state.items()):
        text = repr(float(value)).encode()  # ASCII, no NUL, at most 24 bytes
        n = len(text)
        parts += (_cached(str(key)), _PREFIXES[n], text, _PADDINGS[n])
    data = b''.join(parts)
    padding = len(parts[-1]) - 1  # after the last string: cut off (its NUL stays)
    return data[:len(data) - padding] if padding else data


def encode_diagnostics(stamp_ns: int, level: bytes, name: str, message: str,
                       hardware_id: str, items: Sequence[tuple[str, str]]) -> bytes:
    """Serialized ``/diagnostics`` message (``diagnostic_msgs/DiagnosticArray``): the header
    stamp ``stamp_ns`` [ns, integer >= 0] with an empty ``frame_id``, and one status of
    ``level`` (one byte), ``name``, ``message``, ``hardware_id`` and the ``(key, value)``
    texts ``items`` in order. The bytes rclpy serializes for that message (the padding
    zeros); a text is kept up to its first NUL, as rclpy keeps it.
    """
    sec, nanosec = split_stamp_ns(stamp_ns)
    parts = [CDR_LE, _TIME.pack(sec, nanosec), _string(''), _U32.pack(1), level, b'\x00' * 3,
             _string(name), _string(message), _string(hardware_id), _U32.pack(len(items))]
    for key, value in items:
        parts += (_string(key), _string(value))
    data = b''.join(parts)
    if not items:
        return data
    padding = len(parts[-1]) - 4 - _U32.unpack_from(parts[-1])[0]  # after the last NUL
    return data[:len(data) - padding] if padding else data
