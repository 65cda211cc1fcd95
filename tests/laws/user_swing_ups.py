"""Swing-ups of a user's own, one file, as docs/swing-up.md shows them (test input).

- `Throw`: the thesis's PD throw written anew on the interface's defaults (catches the
  ideal rig at 0.60 s, as the lab's pfl does; settles with the interface's brake).
- `CountingThrow`: `Throw` that counts its swing-ups and settles (``starts``, ``settles``).
- `NanSwingUp`: returns nan after ``NAN_AFTER`` calls.
- `BrokenSwingUp`: raises while it is built.
- `NotASwingUp`: a class with a voltage method but not a SwingUp.
"""

from __future__ import annotations

import math

from pendubot_controller.swing_up.pfl import SwingUpGains, pfl_voltage
from pendubot_controller.swing_up_api import SwingUp

NAN_AFTER = 10


class Throw(SwingUp):
    """V = d11bar (60 (q1_ref - q1) - 9 q1dot) + h1bar + phi1bar (nominal model)."""

    def voltage(self, x, dt):
        return pfl_voltage(x, self.q1_ref, SwingUpGains(60.0, 9.0), self.params)


class CountingThrow(Throw):
    def __init__(self, settings, q1_ref, params):
        super().__init__(settings, q1_ref, params)
        self.starts = self.settles = 0

    def start(self, attempts):
        self.starts += 1

    def begin_settle(self):
        super().begin_settle()
        self.settles += 1


class NanSwingUp(SwingUp):
    def __init__(self, settings, q1_ref, params):
        super().__init__(settings, q1_ref, params)
        self.calls = 0

    def voltage(self, x, dt):
        self.calls += 1
        return math.nan if self.calls > NAN_AFTER else 0.5


class BrokenSwingUp(SwingUp):
    def __init__(self, settings, q1_ref, params):
        raise RuntimeError('cannot build')

    def voltage(self, x, dt):
        return 0.0


class NotASwingUp:
    def voltage(self, x, dt):
        return 0.0
