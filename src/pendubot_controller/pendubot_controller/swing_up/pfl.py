"""The thesis's swing-up (``swing_up_method = 'pfl'``): partial feedback linearisation of
link 1 towards the target (docs/design.md).

    V = d11bar v + h1bar + phi1bar,     v = kp (q1_ref - q1) - kd q1dot

(shared.py). Link 1 follows a second-order reference response and link 2 swings freely;
the supervisor switches to the balance law when the state enters the angle window
``catch_window``. Settling is a PD on link 1. States x: (4,) [q1, q1dot, q2, q2dot] in
rad, rad/s; times t, dt in s; voltages in V.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from pendubot_controller.settings import SupervisorSettings
from pendubot_controller.swing_up.capture import PflCapture
from pendubot_controller.swing_up.shared import (
    State,
    check_settings_fields,
    from_setting,
    hanging_still,
    pfl_parts,
)
from pendubot_model.model import NOMINAL, PendubotParams, upright_error, wrap_angle


@dataclass(frozen=True)
class SwingUpGains:
    """kp [1/s^2], kd [1/s] of the link-1 reference response: the settings swing_up_kp
    and swing_up_kd (defaults and ranges from there)."""

    kp: float = from_setting('swing_up_kp')
    kd: float = from_setting('swing_up_kd')

    def __post_init__(self) -> None:
        check_settings_fields(self)


def pfl_voltage(x: State | list[float], q1_ref: float, gains: SwingUpGains,
                params: PendubotParams = NOMINAL) -> float:
    """Motor voltage [V] that makes link 1 follow q1'' = kp (q1_ref - q1) - kd q1dot.

    x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s; q1_ref [rad]. The q1 error is wrapped,
    so link 1 takes the short way round.
    """
    d11bar, h1bar, phi1bar = pfl_parts(x, params)
    v = gains.kp * wrap_angle(q1_ref - x[0]) - gains.kd * x[1]
    return d11bar * v + h1bar + phi1bar


class PflStrategy:
    """The thesis's PD swing-up as the supervisor's strategy (see the package docstring).

    ``advances``: whether `advance` needs calling every sample (a plain attribute, read
    once a sample).
    """

    advances = False

    def __init__(self, settings: SupervisorSettings, q1_ref: float,
                 params: PendubotParams) -> None:
        self.params = params
        self._gains: SwingUpGains | None = None
        self.reconfigure(settings, q1_ref, 0)

    def reconfigure(self, settings: SupervisorSettings, q1_ref: float, attempts: int) -> None:
        """New settings or target; ``attempts``: swing-ups that timed out so far."""
        self.settings, self.q1_ref = settings, q1_ref

    def advance(self, x: State, dt: float) -> None:
        """Every sample, before anything else."""

    def start(self, attempts: int) -> None:
        """A swing-up begins (after ``attempts`` that timed out)."""

    def ready_to_swing(self, x: State) -> bool:
        return hanging_still(x)

    def in_catch_window(self, x: State) -> bool:
        w = self.settings.catch_window
        return abs(wrap_angle(x[0] - self.q1_ref)) < w and upright_error(x[0], x[2]) < w

    def capture(self, t: float) -> tuple[PflCapture, float] | None:
        """What holds the arm after a catch at t, and until when: nothing."""
        return None

    def voltage(self, x: State, dt: float) -> float:
        return pfl_voltage(x, self.q1_ref, self.gains(), self.params)

    def settle_voltage(self, x: State) -> float:
        s = self.settings
        return s.settle_kp * wrap_angle(-math.pi / 2 - x[0]) - s.settle_kd * x[1]

    def gains(self) -> SwingUpGains:
        """The settings' swing_up_kp, kd as SwingUpGains (made again when they change)."""
        s = self.settings
        gains = self._gains
        if gains is None or gains.kp != s.swing_up_kp or gains.kd != s.swing_up_kd:
            gains = self._gains = SwingUpGains(s.swing_up_kp, s.swing_up_kd)
        return gains
