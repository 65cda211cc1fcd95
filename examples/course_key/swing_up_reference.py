"""The key to the ``swing-up`` exercise: energy pumping with a catch made only where the
capture can hold the arm.

The lab's energy swing-up (docs/swing-up.md: link 1 feedback-linearised with an
input-error observer, link 2's energy pumped to upright, the catch in the capture law's
basin, the capture law, retries) as a swing-up of one's own, with one change: the catch
also waits for link 1 to be slower than `CATCH_RATE_LINK1`. The lab's own test lets link 1
arrive at up to 1.5 rad/s; on a student's rig with friction and th_i 8 % off, a catch at
more than 1 rad/s is where the capture loses the arm again within half a second (measured:
in 2 and 4 of 8 runs on two of three students, none with the stricter catch).

    scripts/start_graph.py --swing-up examples/course_key/swing_up_reference.py:ReferenceSwingUp
"""

from __future__ import annotations

from pendubot_controller.swing_up.energy import EnergyStrategy
from pendubot_controller.swing_up.shared import State

#: [rad/s] catch only with |q1dot| below this.
CATCH_RATE_LINK1 = 1.0


class ReferenceSwingUp(EnergyStrategy):
    """The energy swing-up, caught only with link 1 slower than `CATCH_RATE_LINK1`."""

    def in_catch_window(self, x: State) -> bool:
        return abs(x[1]) < CATCH_RATE_LINK1 and super().in_catch_window(x)
