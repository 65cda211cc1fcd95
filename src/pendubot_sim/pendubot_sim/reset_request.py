"""The sim's ``reset`` service as state, free of ROS: a reset asked for is made at the next step.

`ResetRequests.request` answers a call (``std_srvs/Trigger``: success and a message); the
sim node asks `take` at each step whether to put the arm back at rest in its initial state
(the same encoder zeros: the encoders count from that state) instead of integrating over
the interval. A reset asked for while one is pending is that one; a sim that is stopping
refuses (success false, saying why). Time runs on: the step after the request publishes
sample k + 1 at t_k + dt, the arm at rest, 0 V applied over the interval.
"""

from __future__ import annotations


class ResetRequests:
    """Resets asked for and made (`requested`, `made`), and whether one is pending."""

    def __init__(self) -> None:
        self.pending = False
        self.requested = 0
        self.made = 0

    def request(self, stopping: bool = False) -> tuple[bool, str]:
        """A call of the service: (success, message). ``stopping``: the sim is stopping and
        makes no further step."""
        if stopping:
            return False, 'the sim is stopping: it makes no further step, so no reset'
        self.requested += 1
        if self.pending:
            return True, 'a reset is pending already: the arm is put at rest at the next step'
        self.pending = True
        return True, ('the arm is put at rest in its initial state at the next step (same '
                      'encoder zeros; time runs on)')

    def take(self) -> bool:
        """At a step: True if the arm is to be reset now (the pending reset is then made)."""
        if not self.pending:
            return False
        self.pending = False
        self.made += 1
        return True
