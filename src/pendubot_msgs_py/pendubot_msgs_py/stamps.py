"""Exact conversion between ``builtin_interfaces/Time`` and integer nanoseconds.

Everything is integer arithmetic: a float holds only ~15.9 significant digits, so a round
trip through seconds as float loses nanoseconds for any stamp past about 104 days.
"""

import operator

from builtin_interfaces.msg import Time

from .validation import MessageError, check_stamp_ns

NS_PER_S = 1_000_000_000
#: Largest stamp a ``Time`` message can carry (``sec`` is int32) [ns].
MAX_STAMP_NS = (2**31 - 1) * NS_PER_S + NS_PER_S - 1


def stamp_to_ns(stamp: Time) -> int:
    """Return ``stamp`` as integer nanoseconds, ``sec * 1e9 + nanosec`` computed exactly."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def split_stamp_ns(stamp_ns: int) -> tuple[int, int]:
    """Return ``(sec, nanosec)`` of ``stamp_ns`` [ns, integer, 0 <= stamp_ns <= MAX_STAMP_NS].

    Raises ``MessageError`` (a ``ValueError``) for a negative or too large stamp and
    ``TypeError`` for a non-integer (a float stamp would already have lost precision).
    """
    stamp_ns = operator.index(stamp_ns)
    if not 0 <= stamp_ns <= MAX_STAMP_NS:
        raise MessageError(f'stamp {stamp_ns} ns is outside 0..{MAX_STAMP_NS} ns')
    return divmod(stamp_ns, NS_PER_S)


def ns_to_stamp(stamp_ns: int) -> Time:
    """Return a new ``Time`` message for ``stamp_ns``; the checks of `split_stamp_ns`."""
    sec, nanosec = split_stamp_ns(stamp_ns)
    return Time(sec=sec, nanosec=nanosec)


def checked_stamp_ns(stamp: Time, what: str) -> int:
    """Return ``stamp`` as integer nanoseconds after checking it is a valid, non-negative time.

    Raises ``MessageError`` naming ``what`` (e.g. ``'encoders'``) for ``nanosec >= 1e9`` or a
    negative stamp.
    """
    if stamp.nanosec >= NS_PER_S:
        raise MessageError(f'{what} stamp nanosec must be below 1e9, got {stamp.nanosec}')
    stamp_ns = stamp.sec * NS_PER_S + stamp.nanosec
    check_stamp_ns(stamp_ns, what)
    return stamp_ns
