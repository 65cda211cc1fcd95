"""Validation helpers shared by every ``parse_*`` function, usable by nodes as well.

They check only what the interface itself fixes (joint names, lengths, finiteness, stamp
sign). Range checks that depend on node parameters (voltage limit, angle bounds) belong to
the nodes.
"""

from collections.abc import Iterable, Sequence
import math

from .names import JOINT_NAMES


class MessageError(ValueError):
    """A message does not follow the Pendubot interface; ``str(error)`` says why."""


def check_finite(values: Sequence[float] | float, what: str) -> None:
    """Raise ``MessageError`` unless ``values`` (a float or a sequence of floats) are all finite.

    ``what`` names the field in the message, e.g. ``'encoders position'``.
    """
    if isinstance(values, (int, float)):
        if not math.isfinite(values):
            raise MessageError(f'{what} must be finite, got {values!r}')
        return
    for value in values:
        if not math.isfinite(value):
            raise MessageError(f'{what} must be finite, got {list(values)!r}')


def check_length(values: Sequence, length: int, what: str) -> None:
    """Raise ``MessageError`` unless ``len(values) == length``."""
    if len(values) != length:
        raise MessageError(f'{what} must have {length} elements, got {len(values)}')


def check_joint_names(names: Sequence[str], what: str) -> None:
    """Raise ``MessageError`` unless ``names`` is exactly ``JOINT_NAMES``, in that order."""
    if tuple(names) != JOINT_NAMES:
        raise MessageError(
            f'{what} name must be {list(JOINT_NAMES)!r} in this order, got {list(names)!r}'
        )


def check_stamp_ns(stamp_ns: int, what: str) -> None:
    """Raise ``MessageError`` if the stamp ``stamp_ns`` [ns] is negative."""
    if stamp_ns < 0:
        raise MessageError(f'{what} stamp must not be negative, got {stamp_ns} ns')


#: Plausibility bounds of the loop messages. An angle beyond MAX_ANGLE [rad] (159,000
#: turns), a rate beyond MAX_RATE [rad/s] or an applied voltage beyond MAX_VOLTAGE [V] is
#: no reading of this arm; such finite but absurd values would overflow the observer's and
#: the laws' arithmetic, so the nodes drop them like malformed messages.
MAX_ANGLE = 1e6
MAX_RATE = 1e6
MAX_VOLTAGE = 1e3


def within(values: Iterable[float], bound: float) -> bool:
    """Whether every value is a number in [-bound, bound] (False for nan)."""
    return all(abs(v) <= bound for v in values)


def check_within(values: Iterable[float], bound: float, what: str) -> None:
    """Raise MessageError unless every value is in [-bound, bound]."""
    values = list(values)
    if not within(values, bound):
        raise MessageError(f'{what} must be within +/-{bound:g}, got {values!r}')
