"""Conversions between the loop messages and numpy arrays (docs/design.md).

Layouts (joint order is always ``JOINT_NAMES = ('shoulder', 'elbow')``):

``encoders`` (``sensor_msgs/JointState``, sim -> observer)
    ``position = [q1, q2]`` quantised angles [rad]; ``effort = [V, 0.0]`` where ``V`` is the
    voltage applied over the interval that ended at this sample [V]; ``velocity`` empty;
    ``header.stamp`` the sample time.
``joint_states`` and ``true_state`` (``sensor_msgs/JointState``)
    ``position = [q1, q2]`` [rad], ``velocity = [q1dot, q2dot]`` [rad/s], ``effort`` empty.
    As an array the state is ``x = [q1, q1dot, q2, q2dot]``, shape (4,).
``motor_voltage`` (``std_msgs/Float64``, controller -> sim)
    ``data`` amplifier command [V], disturbance included.

``make_*`` check shapes (``MessageError`` on a wrong one). ``parse_*`` check everything the
interface fixes and raise ``MessageError`` with the reason: wrong joint names or order, wrong
array lengths, non-finite numbers, negative or malformed stamp. Fields a message may carry
by ``JointState`` convention but the interface does not use (``encoders`` velocity,
``joint_states`` effort) are ignored when empty or of length 2.

The lab's loop nodes do not build message objects at all: they take and send serialized
bytes with ``wire``, whose ``decode_*`` accept exactly what the ``parse_*`` here accept.
"""

from array import array

from builtin_interfaces.msg import Time
import numpy as np
from numpy.typing import ArrayLike, NDArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .names import JOINT_NAMES
from .stamps import checked_stamp_ns, ns_to_stamp
from .validation import MessageError, check_finite, check_joint_names, check_length

__all__ = [
    'make_encoders', 'parse_encoders', 'make_joint_states', 'parse_joint_states',
    'make_true_state', 'parse_true_state', 'make_voltage', 'parse_voltage',
]


def _vector(values: ArrayLike, length: int, what: str) -> NDArray[np.float64]:
    """Return ``values`` as a float64 array of shape ``(length,)`` or raise ``MessageError``."""
    vector = np.asarray(values, dtype=np.float64)
    if vector.shape != (length,):
        raise MessageError(f'{what} must have shape ({length},), got {vector.shape}')
    return vector


def _joint_state(stamp: Time, position: array, velocity: array, effort: array) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(JOINT_NAMES)
    msg.position = position
    msg.velocity = velocity
    msg.effort = effort
    return msg


def _check_optional(values: array, what: str) -> None:
    """Accept an unused ``JointState`` field that is empty or has one value per joint."""
    if len(values) not in (0, len(JOINT_NAMES)):
        raise MessageError(
            f'{what} must be empty or have {len(JOINT_NAMES)} elements, got {len(values)}'
        )


def make_encoders(stamp_ns: int, positions: ArrayLike, applied_voltage: float) -> JointState:
    """Build an ``encoders`` message.

    ``stamp_ns``: sample time [ns, integer >= 0]; ``positions``: quantised ``[q1, q2]``
    [rad], shape (2,); ``applied_voltage``: voltage applied over the interval that ended at
    this sample [V].
    """
    q = _vector(positions, 2, 'encoders positions')
    return _joint_state(
        ns_to_stamp(stamp_ns),
        array('d', q.tolist()),
        array('d'),
        array('d', (float(applied_voltage), 0.0)),
    )


def parse_encoders(msg: JointState) -> tuple[int, NDArray[np.float64], float]:
    """Return ``(stamp_ns, positions, applied_voltage)`` of an ``encoders`` message.

    ``stamp_ns`` [ns] int; ``positions`` ``[q1, q2]`` [rad] float64 shape (2,);
    ``applied_voltage`` [V]. Raises ``MessageError`` on a malformed message.
    """
    stamp_ns = checked_stamp_ns(msg.header.stamp, 'encoders')
    check_joint_names(msg.name, 'encoders')
    check_length(msg.position, 2, 'encoders position')
    check_length(msg.effort, 2, 'encoders effort')
    _check_optional(msg.velocity, 'encoders velocity')
    check_finite(msg.position, 'encoders position')
    voltage = msg.effort[0]
    check_finite(voltage, 'encoders effort[0] (applied voltage)')
    return stamp_ns, np.array(msg.position, dtype=np.float64), float(voltage)


def make_joint_states(stamp_ns: int, x: ArrayLike) -> JointState:
    """Build a ``joint_states`` (or ``true_state``) message.

    ``stamp_ns``: stamp [ns, integer >= 0] (for ``joint_states`` that of the encoder sample
    used); ``x``: state ``[q1, q1dot, q2, q2dot]`` [rad, rad/s], shape (4,).
    """
    state = _vector(x, 4, 'state x')
    q1, q1dot, q2, q2dot = state.tolist()
    return _joint_state(
        ns_to_stamp(stamp_ns), array('d', (q1, q2)), array('d', (q1dot, q2dot)), array('d')
    )


def parse_joint_states(
    msg: JointState, what: str = 'joint_states'
) -> tuple[int, NDArray[np.float64]]:
    """Return ``(stamp_ns, x)`` of a ``joint_states`` (or ``true_state``) message.

    ``stamp_ns`` [ns] int; ``x = [q1, q1dot, q2, q2dot]`` [rad, rad/s] float64 shape (4,).
    ``what`` names the topic in error messages. Raises ``MessageError`` on a malformed message.
    """
    stamp_ns = checked_stamp_ns(msg.header.stamp, what)
    check_joint_names(msg.name, what)
    check_length(msg.position, 2, f'{what} position')
    check_length(msg.velocity, 2, f'{what} velocity')
    _check_optional(msg.effort, f'{what} effort')
    check_finite(msg.position, f'{what} position')
    check_finite(msg.velocity, f'{what} velocity')
    q1, q2 = msg.position
    q1dot, q2dot = msg.velocity
    return stamp_ns, np.array((q1, q1dot, q2, q2dot), dtype=np.float64)


def make_true_state(stamp_ns: int, x: ArrayLike) -> JointState:
    """Build a ``true_state`` message: same layout as ``make_joint_states``."""
    return make_joint_states(stamp_ns, x)


def parse_true_state(msg: JointState) -> tuple[int, NDArray[np.float64]]:
    """Parse a ``true_state`` message: same layout as ``parse_joint_states``."""
    return parse_joint_states(msg, 'true_state')


def make_voltage(voltage: float) -> Float64:
    """Build a ``motor_voltage`` message carrying ``voltage`` [V]."""
    return Float64(data=float(voltage))


def parse_voltage(msg: Float64) -> float:
    """Return the command [V] of a ``motor_voltage`` message; ``MessageError`` if non-finite."""
    check_finite(msg.data, 'motor_voltage data')
    return float(msg.data)
