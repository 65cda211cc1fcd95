"""Swing-up/balance supervisor: the lab's state machine, free of ROS.

Phases:
- ``swing_up``: partial feedback linearisation drives link 1 to the target; when the
  state enters the catch window (|q1 - q1_ref| and |q1 + q2 - pi/2| both below
  ``catch_window``, wrapped) the selected balance law takes over.
- ``balance``: the balance law; the disturbance is added to its output
  (``V = u_law + d``). Link 2 leaving upright by more than ``fall_angle`` is a fall.
- ``settle``: after a fall or a loss of estimates, a PD loop on link 1 holds it hanging
  and damps the arm; once both links have been near hanging and nearly still for
  ``settle_time`` the supervisor swings up again.

The first sample decides where to begin: an arm hanging still (or already in the catch
window) is swung up (caught) at once; any other state, e.g. a controller restarted while
the arm moves, is settled first.

Time t [s] and estimate x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s come in once a sample;
a `Command` goes out. Settings change through `configure`, which validates everything
first and changes nothing if a value is refused; a change while balancing keeps the
voltage continuous (the new law's state is matched to the last output).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
import math
from typing import Any

from pendubot_controller.capture import in_capture_basin
from pendubot_controller.gains import BalanceGains, gains_for
from pendubot_controller.law_api import build_law, finite_output, make_context
from pendubot_controller.settings import SWING_UP_METHODS, SupervisorSettings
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
from pendubot_model.model import (
    NOMINAL,
    PendubotParams,
    link2_pendulum,
    upright_error,
    wrap_angle,
)
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, sample_period_ns

__all__ = ['BALANCE', 'PHASES', 'SETTLE', 'SWING_UP', 'SWING_UP_METHODS', 'Command',
           'Supervisor', 'SupervisorSettings', 'finite_state']

SWING_UP, BALANCE, SETTLE = 'swing_up', 'balance', 'settle'
PHASES = (SWING_UP, BALANCE, SETTLE)
_NO_STATE: dict[str, float] = {}  # the law's states outside balance (read-only)
#: A state or balance error (4,) [q1, q1dot, q2, q2dot] in rad, rad/s, as plain floats.
State = tuple[float, float, float, float]


def finite_state(x: object) -> State:
    """x as a (4,) tuple of floats; ValueError unless it is four finite numbers."""
    isfinite = math.isfinite
    try:
        q1, w1, q2, w2 = x  # type: ignore[misc]
        values = (float(q1), float(w1), float(q2), float(w2))
    except (TypeError, ValueError):
        values = None
    if values is None or not (isfinite(values[0]) and isfinite(values[1])
                              and isfinite(values[2]) and isfinite(values[3])):
        raise ValueError(f'supervisor input must be a finite (4,) state, got {x!r}')
    return values


@dataclass(frozen=True)
class Command:
    """One sample's output: voltage = u_law + disturbance (when it applies) [V]; state:
    the balance law's states by name while balancing (empty otherwise)."""

    voltage: float
    u_law: float
    disturbance: float
    phase: str
    mode: str
    state: dict[str, float] = field(default_factory=dict)

    @property
    def sigma(self) -> float:
        """The conditional integrator's state, nan when it is not running."""
        return self.state.get('sigma', math.nan)

    @property
    def zeta(self) -> float:
        """The integral law's state, nan when it is not running."""
        return self.state.get('zeta', math.nan)


class Supervisor:
    """Swing-up, catch, balance, fall detection and recovery for the nominal model."""

    def __init__(self, settings: SupervisorSettings | None = None,
                 params: PendubotParams = NOMINAL,
                 sample_period: float = sample_period_ns(SAMPLE_RATE_HZ) * 1e-9) -> None:
        """sample_period [s]: what the balance law is designed for (its context's dt)."""
        self.params = params
        self.sample_period = float(sample_period)
        self.settings = settings or SupervisorSettings()
        self.gains: BalanceGains = gains_for(self.settings.gain_source, self.settings.target_q1,
                                             params)
        self._context = make_context(self.gains, params, self.sample_period)
        self._law_values = self.settings.law_values()
        self._set_law(self._new_law())
        self.law_faults = 0
        self.last_law_fault = ''
        self.phase: str | None = None
        self.last_u_law = 0.0
        self._last_e: State | None = None
        self._settled_since: float | None = None
        self._last_t: float | None = None
        self.catches = 0
        self.falls = 0
        self.attempts = 0
        self.timeouts = 0
        self._swing_started = 0.0
        self._dob = LinkOneDisturbance(self.settings.swing_up_dob)
        self._estimate = LinkTwoEstimate(link2_pendulum(params),
                                         params.th3 / params.th2, dead_zone=0.01)
        self._energy = self._make_energy(0)
        self._capture: PflCapture | None = None
        self._capture_until = 0.0
        self._swing_up_gains: SwingUpGains | None = None

    # ----------------------------------------------------------------------- settings
    def configure(self, **changes: object) -> None:
        """Change settings by name; raises ValueError (changing nothing) on a bad value,
        a balance law that does not build included."""
        unknown = set(changes) - {f.name for f in fields(SupervisorSettings)}
        if unknown:
            raise ValueError(f'unknown supervisor setting(s): {sorted(unknown)}')
        new = replace(self.settings, **changes)
        gains, context = self.gains, self._context
        if (new.gain_source, new.target_q1) != (self.settings.gain_source,
                                                self.settings.target_q1):
            gains = gains_for(new.gain_source, new.target_q1, self.params)
            context = make_context(gains, self.params, self.sample_period)
        values = new.law_values()
        rebuild = gains is not self.gains or new.integrator_mode != self.settings.integrator_mode
        law = build_law(new.integrator_mode, context, values) if rebuild else None
        # Everything is validated; now commit.
        changed = {k: v for k, v in values.items() if v != self._law_values.get(k)}
        self.settings, self.gains, self._context, self._law_values = new, gains, context, values
        if law is not None:
            self._install(law)
        elif changed:
            setter = getattr(self.law, 'set_parameters', None)
            if setter is None or not setter(**changed):
                self._install(self._new_law())
            elif self.phase == BALANCE and self._last_e is not None:
                self.law.match_output(self.last_u_law, self._last_e)
        self._dob.bandwidth = new.swing_up_dob
        self._energy = self._make_energy(self.attempts)

    def _start_swing_up(self, t: float) -> None:
        """Begin a swing-up at t [s]; after a timeout the energy target is changed."""
        self.phase = SWING_UP
        self._swing_started = t
        if self.settings.swing_up_method == 'energy':
            self._energy = self._make_energy(self.attempts)

    def _make_energy(self, attempt: int) -> EnergySwingUp:
        """The energy swing-up of attempt ``attempt`` (0 first): its energy target is
        swing_up_energy times th5 g0, then +step, -step, +2 step, -2 step, ... (a retry
        that failed may have had too little energy or too much)."""
        s = self.settings
        k = (attempt + 1) // 2
        offset = k * s.retry_energy_step * (1.0 if attempt % 2 else -1.0)
        energy = EnergySwingUp(self.gains.q_ref[0], EnergyGains(
            s.swing_up_kp, s.swing_up_kd, s.swing_up_ke, s.swing_up_a_max,
            max(s.swing_up_energy + offset, 0.1), s.swing_up_coast, s.swing_up_apex_gain),
            self.params, self._dob)
        energy.trim = getattr(self, '_energy', energy).trim
        if self.settings.swing_up_estimate:
            energy.estimate = self._estimate
        return energy

    def _new_law(self) -> Any:
        """A fresh instance of the settings' balance law (LawSpecError if it fails)."""
        return build_law(self.settings.integrator_mode, self._context, self._law_values)

    def _install(self, law: Any) -> None:
        """Make ``law`` the balance law; while balancing, matched to the last output."""
        if self.phase == BALANCE and self._last_e is not None:
            match = getattr(law, 'match_output', None)
            if match is not None:
                match(self.last_u_law, self._last_e)
        self._set_law(law)

    def _set_law(self, law: Any) -> None:
        self.law = law
        step = getattr(law, 'step', None)
        if step is None:
            def step(e: State, dt: float) -> float:
                u = law.output(e)
                law.advance(e, dt)
                return u
        self._step_law = step
        state = getattr(law, 'state', None)
        self._law_state = state if state is not None else dict

    def _law_failed(self, err: Exception) -> tuple[float, float, float, dict[str, float]]:
        """The balance law raised or gave no finite number: 0 V for this sample, counted,
        and recovery as after a fall."""
        self.law_faults += 1
        self.last_law_fault = f'{type(err).__name__}: {err}'
        self._enter_settle()
        self.last_u_law = 0.0
        return 0.0, 0.0, 0.0, _NO_STATE

    def balance_error(self, x: State) -> State:
        """e: (4,) = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot), angles wrapped [rad, rad/s]."""
        q1_ref, q2_ref = self.gains.q_ref
        return (wrap_angle(x[0] - q1_ref), x[1], wrap_angle(x[2] - q2_ref), x[3])

    # ------------------------------------------------------------------------- phases
    def notify_estimates_lost(self) -> None:
        """Estimates stopped: drop the balance and recover from hanging when they return."""
        self._enter_settle()

    def _enter_settle(self) -> None:
        self.phase = SETTLE
        self._settled_since = None

    def _in_catch_window(self, x: State) -> bool:
        s = self.settings
        w = s.catch_window
        if s.swing_up_method == 'energy':
            # link 2's unstable mode small enough for the capture law (capture.py)
            a = self._estimate.a if s.swing_up_estimate else (
                link2_pendulum(self.params))
            return in_capture_basin(x, self.gains.q_ref[0], a, s.catch_rate, w,
                                    s.catch_rate_link1)
        return (abs(wrap_angle(x[0] - self.gains.q_ref[0])) < w
                and upright_error(x[0], x[2]) < w)

    def _fallen(self, x: State) -> bool:
        return upright_error(x[0], x[2]) > self.settings.fall_angle

    @staticmethod
    def _hanging_still(x: State) -> bool:
        return (abs(wrap_angle(x[0] + math.pi / 2)) < 0.1 and abs(wrap_angle(x[2])) < 0.1
                and abs(x[1]) < 0.3 and abs(x[3]) < 0.3)

    def _ready_to_swing(self, x: State) -> bool:
        """Hanging still; for the energy swing-up, link 1 hanging still with link 2 at
        most gently swinging (E2 below -0.8 th5 g0, about 37 deg): pumping starts from
        there as well."""
        if self.settings.swing_up_method != 'energy':
            return self._hanging_still(x)
        p = self.params
        return (abs(wrap_angle(x[0] + math.pi / 2)) < 0.1 and abs(x[1]) < 0.3
                and link2_energy(x, p) < -0.8 * p.th5 * p.g0)

    def _settled(self, t: float, x: State) -> bool:
        if not self._ready_to_swing(x):
            self._settled_since = None
            return False
        if self._settled_since is None:
            self._settled_since = t
        return t - self._settled_since >= self.settings.settle_time

    def update(self, t: float, x: Sequence[float]) -> Command:
        """Command for the sample at time t [s] from the estimate x: (4,)."""
        voltage, u, d, state = self.step(t, x)
        return Command(voltage, u, d, self.phase, self.settings.integrator_mode, state)

    def step(self, t: float, x: Sequence[float]) -> tuple[float, float, float,
                                                           dict[str, float]]:
        """`update` without the `Command`: (voltage, u_law, disturbance [V], the law's
        states by name) of the sample at time t [s] from the estimate x: (4,); the phase
        is `phase`. A law that raises or returns no finite number gets 0 V (see
        `law_faults`)."""
        x = finite_state(x)
        if not math.isfinite(t):
            raise ValueError(f'supervisor input must be a finite time, got {t!r}')
        s = self.settings
        energy = s.swing_up_method == 'energy'
        last_t = self._last_t
        dt = 0.0 if last_t is None else max(t - last_t, 0.0)
        self._last_t = t
        if energy:
            self._dob.advance(x[1], dt)
        if self.phase is None:
            self.phase = (SWING_UP if self._hanging_still(x) or self._in_catch_window(x)
                          else SETTLE)
            self._swing_started = t
        if self.phase == BALANCE and self._fallen(x):
            self.falls += 1
            self._enter_settle()
        if self.phase == SETTLE and self._settled(t, x):
            self._start_swing_up(t)
        if (self.phase == SWING_UP and energy
                and t - self._swing_started > s.swing_up_timeout):
            self.timeouts += 1
            self.attempts += 1
            self._enter_settle()  # not caught in time: settle, then try again, changed
        if self.phase == SWING_UP and self._in_catch_window(x):
            self.phase = BALANCE
            self.catches += 1
            try:
                self._set_law(self._new_law())
            except ValueError as err:
                return self._law_failed(err)
            self._capture = None
            if energy and s.capture_time > 0.0:
                link2 = ((self._estimate.a, self._estimate.b) if s.swing_up_estimate
                         else None)
                self._capture = PflCapture(self.gains.q_ref[0], self.params, dob=self._dob,
                                           link2=link2)
                self._capture_until = t + s.capture_time
        phase = self.phase
        if phase == BALANCE:
            e = self.balance_error(x)
            capture = self._capture
            if capture is not None and t >= self._capture_until:
                capture = self._capture = None  # hand over without a jump in the voltage
                self.law.match_output(self.last_u_law, e)
            self._last_e = e
            if capture is not None:
                u = capture.voltage(x, dt)
                state = self._law_state()
            else:
                try:
                    u = self._step_law(e, dt)
                    if type(u) is not float or u - u != 0.0:  # not a finite float
                        u = finite_output(u)
                    state = self._law_state()
                except Exception as err:  # noqa: BLE001 - a user's law may raise anything
                    return self._law_failed(err)
            d = s.disturbance_voltage
        else:
            if phase == SWING_UP and energy:
                self._estimate.advance(x, self._dob.v_last + self._dob.d_hat, dt)
                u = self._energy.voltage(x)
            elif phase == SWING_UP:
                u = pfl_voltage(x, self.gains.q_ref[0], self._pfl_gains(), self.params)
            elif energy:
                u = self._energy.settle_voltage(x, s.settle_kp, s.settle_kd)
            else:
                u = s.settle_kp * wrap_angle(-math.pi / 2 - x[0]) - s.settle_kd * x[1]
            d = s.disturbance_voltage if s.disturbance_in_swing_up else 0.0
            state = _NO_STATE
        self.last_u_law = u
        return u + d, u, d, state

    def _pfl_gains(self) -> SwingUpGains:
        """The settings' swing_up_kp, kd as SwingUpGains (made again when they change)."""
        s = self.settings
        gains = self._swing_up_gains
        if gains is None or gains.kp != s.swing_up_kp or gains.kd != s.swing_up_kd:
            gains = self._swing_up_gains = SwingUpGains(s.swing_up_kp, s.swing_up_kd)
        return gains
