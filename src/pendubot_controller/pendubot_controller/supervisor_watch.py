"""What the supervisor waits for, how long, and what it says when it waits longer; free of ROS.

- A swing-up lasts at most ``swing_up_timeout``; then the arm is settled and thrown again.
- A settle waits for the arm to rest: link 1 (for the thesis's throw, link 2 too) still
  within `REST_BAND` for ``settle_time``, judged from the angles (`RestWatch`; the velocity
  estimates are biased by a torque the observer does not know of), and hanging as the
  strategy says. Its bound is ``settle_time`` + `SETTLE_ALLOWANCE` (an arm left whirling by
  a fall came to rest within 9 s in every run measured); past it the settle is reported and
  the band it waits for widens by `REST_BAND` for every further ``settle_time``, so an arm
  that never comes quite to rest (torque pulses every second or two) is thrown from the
  calmest it gets instead of waiting for ever.
- A swing-up misses when it is not caught in time or its catch falls within
  `HELD_BALANCE`; from `MISSES_REPORTED` misses in a row on it is reported, until a
  balance is held for `HELD_BALANCE`.

`PhaseWatch.warning` is the report ('' while nothing is overdue): the controller node puts
it on /diagnostics (WARN), and the starter's status line shows it. Times t in s.
"""

from __future__ import annotations

import math

from pendubot_controller.swing_up.shared import RestWatch, State

#: [rad] the band within which a link's angle must stay to rest; [s] its smoothing.
REST_BAND, REST_SMOOTHING = 0.05, 0.05
#: [s] a settle's bound beyond ``settle_time``.
SETTLE_ALLOWANCE = 14.0
#: [s] a balance held this long after the catch counts as balanced (a fall before: a miss).
HELD_BALANCE = 2.0
#: Misses in a row from which on they are reported.
MISSES_REPORTED = 3


class PhaseWatch:
    """The settle's rest watch and bound, and the swing-ups that missed (module docstring)."""

    def __init__(self) -> None:
        self.rest = RestWatch(REST_BAND, REST_SMOOTHING)
        self.settle_started: float | None = None
        self.caught_at = -math.inf
        self._thrown = False
        #: swing-ups in a row that missed; what the last one did
        self.misses = 0
        self.last_miss = ''
        self._link2 = True
        self._settle_time = 1.0

    def enter_settle(self) -> None:
        """A settle begins (its clock starts at its first sample)."""
        self.rest.reset()
        self.settle_started = None

    def rested(self, t: float, x: State, settle_time: float, link2: bool) -> bool:
        """A settle's sample at t, x: (4,): whether link 1 (and with ``link2`` link 2) has
        rested for ``settle_time`` [s]."""
        if self.settle_started is None:
            self.settle_started = t
        self._link2, self._settle_time = link2, settle_time
        over = t - self.settle_started - settle_time - SETTLE_ALLOWANCE
        self.rest.band = REST_BAND * (1.0 + over / settle_time) if over > 0.0 else REST_BAND
        still1, still2 = self.rest.update(t, x)
        return (min(still1, still2) if link2 else still1) >= settle_time

    def caught(self, t: float, thrown: bool) -> None:
        """A catch at t; ``thrown``: of a swing-up (not a start in the catch window)."""
        self.caught_at = t
        self._thrown = thrown

    def balancing(self, t: float) -> None:
        """A balance sample at t: a balance held for `HELD_BALANCE` ends a run of misses."""
        if t - self.caught_at >= HELD_BALANCE:
            self.misses = 0

    def fell(self, t: float) -> bool:
        """A fall at t; True if a thrown catch fell within `HELD_BALANCE` (the throw
        missed)."""
        held = t - self.caught_at
        if held >= HELD_BALANCE or not self._thrown:
            return False
        self.misses += 1
        self.last_miss = f'caught, and fell {held:.1f} s later'
        return True

    def timed_out(self, timeout: float) -> None:
        """A swing-up not caught within ``timeout`` [s]."""
        self.misses += 1
        self.last_miss = f'not caught within {timeout:g} s'

    def warning(self, t: float, settling: bool) -> str:
        """What is overdue at t ('' if nothing): a settle past its bound (``settling``: the
        phase is settle), a run of `MISSES_REPORTED` or more misses."""
        parts = []
        if settling and self.settle_started is not None:
            waited = t - self.settle_started
            bound = self._settle_time + SETTLE_ALLOWANCE
            if waited > bound:
                links = 'both links' if self._link2 else 'link 1'
                parts.append(f'settle for {waited:.0f} s (bound {bound:g} s): waiting for '
                             f'{links} to rest hanging, within {self.rest.band:.2f} rad for '
                             f'{self._settle_time:g} s')
        if self.misses >= MISSES_REPORTED:
            parts.append(f'not balanced: {self.misses} swing-ups in a row missed (last: '
                         f'{self.last_miss}); throwing again')
        return '; '.join(parts)
