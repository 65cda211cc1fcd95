"""A typical wrong answer to the ``swing-up`` exercise: the thesis's throw as it stands.

Link 1 is feedback-linearised and sent to the target by a fixed PD (kp = 60/s^2,
kd = 9/s, docs/design.md) and link 2 is flung up. On the ideal rig at 75 deg this catches
at 0.60 s; on a student's rig (friction, th_i off by up to 8 %, another target) link 2
arrives too fast or too slow, and a catch, if any, falls: nothing corrects the throw.
"""

from __future__ import annotations

from pendubot_controller.swing_up.pfl import SwingUpGains, pfl_voltage
from pendubot_controller.swing_up.shared import State
from pendubot_controller.swing_up_api import SwingUp

GAINS = SwingUpGains(kp=60.0, kd=9.0)


class ThesisThrow(SwingUp):
    """V = d11bar (kp (q1_ref - q1) - kd q1dot) + h1bar + phi1bar, on the nominal model."""

    def voltage(self, x: State, dt: float) -> float:
        return pfl_voltage(x, self.q1_ref, GAINS, self.params)
