"""The thesis's swing-up (``swing_up_method = 'pfl'``): partial feedback linearisation of
link 1 towards the target (docs/design.md).

    V = d11bar v + h1bar + phi1bar,     v = kp (q1_ref - q1) - kd q1dot

(shared.py). Link 1 follows a second-order reference response and link 2 swings freely;
the supervisor switches to the balance law when the state enters the angle window
``catch_window``. The first throw is the thesis's, from hanging still.

Settling is the energy swing-up's brake on link 1 with its input-error observer
(`settle_brake`), so the arm comes to hang straight down whatever constant torque acts on
it, plus an integral of link 1's angle error (`SETTLE_KI`): without it the brake's damping
of a biased velocity estimate (a torque the observer does not know of biases it, by 0.2
rad/s at 0.3 V) holds link 1 a degree off. The supervisor throws again once both links
rest. The throw is made for an ideal rig and catches only from within a degree or two of
hanging still: a throw again adds the voltage the settle held the arm with beyond what the
nominal model needs there (the constant torque it found, smoothed, `offset`), and a throw that
missed changes the stiffness kp of the next: up after link 2 was not caught within
swing_up_timeout (short of upright), down after a catch that fell within HELD_BALANCE
(over it), by `TRIM_STEP` at first, twice the last step after two misses the same way,
half of it after a turn (within `TRIM_STEP_MIN` and `TRIM_STEP_MAX`), kp staying within
`TRIM_LIMITS` of swing_up_kp. States x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s; times
t, dt in s; voltages in V.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from pendubot_controller.settings import SupervisorSettings
from pendubot_controller.swing_up.shared import (
    LinkOneDisturbance,
    State,
    check_settings_fields,
    from_setting,
    pfl_parts,
    pfl_terms,
    setting_range,
    settle_brake,
)
from pendubot_controller.swing_up_api import SwingUp
from pendubot_model.model import NOMINAL, PendubotParams, wrap_angle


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


#: The first change of kp after a missed throw, as a fraction of it; the smallest; the most.
TRIM_STEP, TRIM_STEP_MIN, TRIM_STEP_MAX = 0.05, 0.01, 0.1
#: (low, high): kp stays within these multiples of swing_up_kp.
TRIM_LIMITS = (0.7, 1.3)
#: The settle's integral: gain [V/(rad s)], integrating within this of hanging [rad], at
#: most this [V].
SETTLE_KI, SETTLE_KI_WINDOW, SETTLE_KI_LIMIT = 1.0, 0.3, 0.5
#: [s] the smoothing of the voltage the settle holds the arm with (the throw's `offset`):
#: the input-error observer's estimate moves by 0.1 V from sample to sample at 1250 counts.
HOLD_SMOOTHING = 0.5


class PflStrategy(SwingUp):
    """The thesis's PD swing-up as the supervisor's strategy (see the package docstring).

    ``advances``: whether `advance` needs calling every sample (a plain attribute, read
    once a sample).
    """

    advances = False
    #: Both links must rest before a throw (the supervisor's rest watch).
    link2_must_rest = True

    def __init__(self, settings: SupervisorSettings, q1_ref: float,
                 params: PendubotParams) -> None:
        self.params = params
        self._gains: SwingUpGains | None = None
        self.dob = LinkOneDisturbance(settings.swing_up_dob)
        self._integral = 0.0  # of link 1's angle error in the settle [rad s]
        #: [V] added to the throw: the constant torque the last settle found (0 at first).
        self.offset = 0.0
        self._held = 0.0
        #: kp of the next throw, as a multiple of swing_up_kp.
        self.trim = 1.0
        self._step = TRIM_STEP
        self._last_way = 0
        self.reconfigure(settings, q1_ref, 0)

    def reconfigure(self, settings: SupervisorSettings, q1_ref: float, attempts: int) -> None:
        """New settings or target; ``attempts``: swing-ups that timed out so far."""
        self.settings, self.q1_ref = settings, q1_ref
        self.dob.bandwidth = settings.swing_up_dob

    def advance(self, x: State, dt: float) -> None:
        """Every sample, before anything else."""

    def start(self, attempts: int) -> None:
        """A swing-up begins (after ``attempts`` that timed out)."""
        self.offset = self._held

    def begin_settle(self) -> None:
        """A settle begins: its input-error observer and integral start afresh."""
        self.dob = LinkOneDisturbance(self.settings.swing_up_dob)
        self._integral = 0.0
        self._held = 0.0

    def missed(self, overshot: bool) -> None:
        """A throw missed: link 2 went over upright (``overshot``: a catch that fell soon)
        or fell short of it (not caught in time); the next throw's kp moves against it."""
        way = -1 if overshot else 1
        if way == -self._last_way:
            self._step = max(self._step / 2.0, TRIM_STEP_MIN)
        elif way == self._last_way:
            self._step = min(self._step * 2.0, TRIM_STEP_MAX)
        self._last_way = way
        self.trim = min(max(self.trim * (1.0 + way * self._step), TRIM_LIMITS[0]),
                        TRIM_LIMITS[1])

    def voltage(self, x: State, dt: float) -> float:
        v = pfl_voltage(x, self.q1_ref, self.gains(), self.params)
        if self.offset:
            v += self.offset
        return v

    def settle_voltage(self, x: State, dt: float) -> float:
        """`settle_brake` with the integral; what it holds the arm with beyond the nominal
        model's voltage there is the next throw's `offset`."""
        s, dob = self.settings, self.dob
        dob.advance(x[1], dt)
        held = -pfl_terms(x, self.params)[0] * dob.d_hat  # [V], noisy sample to sample
        self._held += dt / (HOLD_SMOOTHING + dt) * (held - self._held)
        e = wrap_angle(-math.pi / 2 - x[0])
        if abs(e) < SETTLE_KI_WINDOW:
            limit = SETTLE_KI_LIMIT / SETTLE_KI
            self._integral = min(max(self._integral + e * dt, -limit), limit)
        return settle_brake(x, s.settle_kp, s.settle_kd, dob, self.params,
                            SETTLE_KI * self._integral)

    def gains(self) -> SwingUpGains:
        """The settings' swing_up_kp (times `trim`), kd as SwingUpGains (made again when
        they change)."""
        s = self.settings
        gains = self._gains
        kp = s.swing_up_kp
        if self.trim != 1.0:
            low, high = setting_range('swing_up_kp')
            kp = min(max(kp * self.trim, low), high)
        if gains is None or gains.kp != kp or gains.kd != s.swing_up_kd:
            gains = self._gains = SwingUpGains(kp, s.swing_up_kd)
        return gains
