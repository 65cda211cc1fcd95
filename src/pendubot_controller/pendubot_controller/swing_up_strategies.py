"""The supervisor's two swing-ups as strategies: what differs between them, in one place.

The supervisor (supervisor.py) runs the phases; it settles the arm and swings up again when
a swing-up is not caught within ``swing_up_timeout``, whichever the strategy. A strategy
says, for its swing-up, when the arm is ready to swing, when a swing-up is caught, the
voltage while swinging up and while settling, and what holds the arm right after the catch.

- `PflStrategy` (``swing_up_method = 'pfl'``): the thesis's partial feedback linearisation
  of link 1 towards the target, caught in the angle window, settled by a PD on link 1.
- `EnergyStrategy` (``'energy'``, docs/swing-up.md): energy pumping of link 2 with an
  input-error observer on link 1 and an estimate of link 2, caught in the capture law's
  basin, held by the capture law for ``capture_time``, retried with another energy target
  after a timeout.

States x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s; times t, dt in s; voltages in V.
"""

from __future__ import annotations

import math

from pendubot_controller.capture import in_capture_basin
from pendubot_controller.settings import SupervisorSettings
from pendubot_controller.swing_up import (
    EnergyGains,
    EnergySwingUp,
    LinkOneDisturbance,
    LinkTwoEstimate,
    PflCapture,
    SwingUpGains,
    link2_energy,
    pfl_voltage,
)
from pendubot_model.model import PendubotParams, link2_pendulum, upright_error, wrap_angle

State = tuple[float, float, float, float]


def hanging_still(x: State) -> bool:
    """Both links hanging (within 0.1 rad) and nearly still (0.3 rad/s)."""
    return (abs(wrap_angle(x[0] + math.pi / 2)) < 0.1 and abs(wrap_angle(x[2])) < 0.1
            and abs(x[1]) < 0.3 and abs(x[3]) < 0.3)


class PflStrategy:
    """The thesis's PD swing-up (partial feedback linearisation of link 1).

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
        return pfl_voltage(x, self.q1_ref, self._pd_gains(), self.params)

    def settle_voltage(self, x: State) -> float:
        s = self.settings
        return s.settle_kp * wrap_angle(-math.pi / 2 - x[0]) - s.settle_kd * x[1]

    def _pd_gains(self) -> SwingUpGains:
        """The settings' swing_up_kp, kd as SwingUpGains (made again when they change)."""
        s = self.settings
        gains = self._gains
        if gains is None or gains.kp != s.swing_up_kp or gains.kd != s.swing_up_kd:
            gains = self._gains = SwingUpGains(s.swing_up_kp, s.swing_up_kd)
        return gains


class EnergyStrategy:
    """Energy pumping with retries and a capture law (docs/swing-up.md)."""

    advances = True

    def __init__(self, settings: SupervisorSettings, q1_ref: float,
                 params: PendubotParams) -> None:
        self.params = params
        self.dob = LinkOneDisturbance(settings.swing_up_dob)
        self.estimate = LinkTwoEstimate(link2_pendulum(params), params.th3 / params.th2,
                                        dead_zone=0.01)
        self.pump: EnergySwingUp | None = None
        self.reconfigure(settings, q1_ref, 0)

    def reconfigure(self, settings: SupervisorSettings, q1_ref: float, attempts: int) -> None:
        self.settings, self.q1_ref = settings, q1_ref
        self.dob.bandwidth = settings.swing_up_dob
        self.pump = self._make_pump(attempts)

    def _make_pump(self, attempt: int) -> EnergySwingUp:
        """The pump of attempt ``attempt`` (0 first): its energy target is swing_up_energy
        times th5 g0, then +step, -step, +2 step, -2 step, ... (a retry that failed may
        have had too little energy or too much)."""
        s = self.settings
        k = (attempt + 1) // 2
        offset = k * s.retry_energy_step * (1.0 if attempt % 2 else -1.0)
        pump = EnergySwingUp(self.q1_ref, EnergyGains(
            s.swing_up_kp, s.swing_up_kd, s.swing_up_ke, s.swing_up_a_max,
            max(s.swing_up_energy + offset, 0.1), s.swing_up_coast, s.swing_up_apex_gain),
            self.params, self.dob)
        if self.pump is not None:
            pump.trim = self.pump.trim
        if s.swing_up_estimate:
            pump.estimate = self.estimate
        return pump

    def advance(self, x: State, dt: float) -> None:
        self.dob.advance(x[1], dt)

    def start(self, attempts: int) -> None:
        self.pump = self._make_pump(attempts)

    def ready_to_swing(self, x: State) -> bool:
        """Link 1 hanging still with link 2 at most gently swinging (E2 below -0.8 th5 g0,
        about 37 deg): pumping starts from there as well."""
        p = self.params
        return (abs(wrap_angle(x[0] + math.pi / 2)) < 0.1 and abs(x[1]) < 0.3
                and link2_energy(x, p) < -0.8 * p.th5 * p.g0)

    def in_catch_window(self, x: State) -> bool:
        """Link 2's unstable mode small enough for the capture law (capture.py)."""
        s = self.settings
        a = self.estimate.a if s.swing_up_estimate else link2_pendulum(self.params)
        return in_capture_basin(x, self.q1_ref, a, s.catch_rate, s.catch_window,
                                s.catch_rate_link1)

    def capture(self, t: float) -> tuple[PflCapture, float] | None:
        s = self.settings
        if s.capture_time <= 0.0:
            return None
        link2 = (self.estimate.a, self.estimate.b) if s.swing_up_estimate else None
        return (PflCapture(self.q1_ref, self.params, dob=self.dob, link2=link2),
                t + s.capture_time)

    def voltage(self, x: State, dt: float) -> float:
        self.estimate.advance(x, self.dob.v_last + self.dob.d_hat, dt)
        return self.pump.voltage(x)

    def settle_voltage(self, x: State) -> float:
        s = self.settings
        return self.pump.settle_voltage(x, s.settle_kp, s.settle_kd)


#: swing_up_method -> its strategy class.
STRATEGIES = {'pfl': PflStrategy, 'energy': EnergyStrategy}
SwingUpStrategy = PflStrategy | EnergyStrategy
