"""node_tools pieces that need no running graph."""

from __future__ import annotations

import os
import signal

import pytest

from pendubot_msgs_py.node_tools import SignalStop


@pytest.fixture
def own_signal_handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_asks_the_loop_to_stop_and_says_which(own_signal_handlers,
                                                       signum: signal.Signals) -> None:
    stop = SignalStop()
    assert not stop.is_set() and stop.why is None
    os.kill(os.getpid(), signum)  # the handler runs before kill returns to Python code
    assert stop.is_set() and stop.why == signum.name


def test_the_first_reason_stays(own_signal_handlers) -> None:
    stop = SignalStop()
    stop.request('duration reached')
    os.kill(os.getpid(), signal.SIGTERM)
    assert stop.is_set() and stop.why == 'duration reached'
