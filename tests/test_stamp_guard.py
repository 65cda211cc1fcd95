"""Stamp ordering: a backwards stamp is dropped, a restarted clock is followed."""

import pytest

from pendubot_msgs_py.stamp_guard import StampGuard, StampVerdict
from pendubot_msgs_py.validation import MessageError


def test_increasing_stamps_pass_and_a_single_old_one_is_dropped() -> None:
    guard = StampGuard(restart_after=3)
    assert guard.check(10, 'x') is StampVerdict.IN_ORDER
    assert guard.check(20, 'x') is StampVerdict.IN_ORDER
    with pytest.raises(MessageError, match='not after the previous 20 ns'):
        guard.check(5, 'x')
    with pytest.raises(MessageError):
        guard.check(20, 'x')  # a repeated stamp is not new either
    assert guard.check(30, 'x') is StampVerdict.IN_ORDER
    assert guard.last_ns == 30


def test_a_run_of_increasing_earlier_stamps_is_a_restarted_clock() -> None:
    guard = StampGuard(restart_after=3)
    guard.check(1_000, 'x')
    for stamp in (0, 2):
        with pytest.raises(MessageError):
            guard.check(stamp, 'x')
    assert guard.check(4, 'x') is StampVerdict.RESTART
    assert guard.check(6, 'x') is StampVerdict.IN_ORDER


def test_old_stamps_that_do_not_increase_never_restart() -> None:
    guard = StampGuard(restart_after=3)
    guard.check(1_000, 'x')
    for _ in range(10):
        with pytest.raises(MessageError):
            guard.check(7, 'x')
    assert guard.last_ns == 1_000
