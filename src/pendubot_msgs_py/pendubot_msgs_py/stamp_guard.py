"""Ordering of sample stamps: drop a stamp going backwards, follow a restarted clock.

A single message stamped earlier than the last accepted one is dropped (it must not
poison an observer or an integrator). But a sim restarted in lockstep starts its clock
at 0 again: when ``restart_after`` messages in a row are all earlier than the last
accepted stamp and increase among themselves, they are a new time base and the guard
says so, so that the node can restart its estimator from them.
"""

from __future__ import annotations

from enum import Enum

from .validation import MessageError


class StampVerdict(Enum):
    """What to do with a message: use it, or use it after restarting from it."""

    IN_ORDER = 'in order'
    RESTART = 'restart'


class StampGuard:
    """Checks that stamps [ns] increase; see the module docstring."""

    def __init__(self, restart_after: int = 10) -> None:
        self.restart_after = restart_after
        self.last_ns: int | None = None
        self._run: list[int] = []

    def check(self, stamp_ns: int, what: str) -> StampVerdict:
        """Verdict for a message stamped stamp_ns; raises MessageError to drop it."""
        if self.last_ns is None or stamp_ns > self.last_ns:
            self.last_ns = stamp_ns
            self._run.clear()
            return StampVerdict.IN_ORDER
        if self._run and stamp_ns <= self._run[-1]:
            self._run.clear()
        self._run.append(stamp_ns)
        if len(self._run) >= self.restart_after:
            self.last_ns = stamp_ns
            self._run.clear()
            return StampVerdict.RESTART
        raise MessageError(f'{what} stamp {stamp_ns} ns is not after the previous '
                           f'{self.last_ns} ns')
