"""Swing-up/balance supervisor: the lab's state machine, free of ROS.

Phases:
- ``swing_up``: the swing-up ``swing_up_method`` names (swing_up_api.py: the lab's, in
  the swing_up package, the thesis's partial feedback linearisation of link 1 or energy
  pumping, or one of one's own) swings the arm up; when it
  says the state is caught (for the thesis's, |q1 - q1_ref| and |q1 + q2 - pi/2| both
  below ``catch_window``, wrapped) the balance law (law_api.py) takes over.
- ``balance``: the balance law; the disturbance is added to its output
  (``V = u_law + d``). Link 2 leaving upright by more than ``fall_angle`` is a fall.
- ``settle``: after a fall, a swing-up not caught within ``swing_up_timeout``, a loss of
  estimates or a failed balance law, a brake on link 1 (a PD with the input error it
  observes removed) brings the arm to hang straight down, whatever constant torque acts
  on it; once it rests (link 1, for the thesis's throw both links, still for
  ``settle_time``, judged from the angles) and hangs as the strategy wants, the supervisor
  swings up again. A settle past its bound, or swing-ups that keep missing, are reported
  (`warning`, supervisor_watch.py): the supervisor never waits silently.

The first sample decides where to begin: an arm hanging still (or already in the catch
window) is swung up (caught) at once; any other state, e.g. a controller restarted while
the arm moves, is settled first.

Time t [s] and estimate x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s come in once a sample;
a `Command` goes out. Settings change through `configure`, which validates everything
first and changes nothing if a value is refused; a change while balancing keeps the
voltage continuous (the new law's state is matched to the last output). `configure` is
`prepare` (the check, then a job that does the work: gains, a law designed again) and
`commit` (quick): the controller node runs the job off the sample path and commits at a
sample boundary (live_change.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import copy
from dataclasses import dataclass, field, fields
import math
from typing import Any

from pendubot_controller.gains import BalanceGains, gains_for
from pendubot_controller.law_api import LawContext, build_law, finite_output, make_context
from pendubot_controller.settings import SWING_UP_METHODS, SupervisorSettings, settings_with
from pendubot_controller.supervisor_watch import PhaseWatch
from pendubot_controller.swing_up.capture import PflCapture
from pendubot_controller.swing_up.shared import hanging_still
from pendubot_controller.swing_up_api import SwingUp, build_swing_up
from pendubot_model.model import NOMINAL, PendubotParams, upright_error, wrap_angle
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, sample_period_ns

__all__ = ['BALANCE', 'PHASES', 'SETTLE', 'SWING_UP', 'SWING_UP_METHODS', 'Command',
           'Reconfiguration', 'Supervisor', 'SupervisorSettings', 'finite_state']

SWING_UP, BALANCE, SETTLE = 'swing_up', 'balance', 'settle'
PHASES = (SWING_UP, BALANCE, SETTLE)
_NO_STATE: dict[str, float] = {}  # the law's states outside balance (read-only)
#: A state or balance error (4,) [q1, q1dot, q2, q2dot] in rad, rad/s, as plain floats.
State = tuple[float, float, float, float]


def finite_state(x: object) -> State:
    """x as a (4,) tuple of floats; ValueError unless it is four finite numbers."""
    if type(x) is tuple and len(x) == 4:  # the in-process loop's estimate: checked, as is
        q1, w1, q2, w2 = x
        if (type(q1) is float and type(w1) is float and type(q2) is float
                and type(w2) is float and q1 - q1 == 0.0 and w1 - w1 == 0.0
                and q2 - q2 == 0.0 and w2 - w2 == 0.0):  # x - x is nan for nan and inf
            return x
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


@dataclass(frozen=True)
class Reconfiguration:
    """A change of settings made ready by `Supervisor.prepare`: the settings it was
    prepared from and the new ones, their gains and law context, the balance law's
    parameter values, the law to install (None: the running one stays), and the swing-up
    a new swing_up_method names (None: one the supervisor has built already)."""

    based_on: SupervisorSettings
    settings: SupervisorSettings
    gains: BalanceGains
    context: LawContext
    values: dict[str, Any]
    law: Any | None
    swing_up: SwingUp | None = None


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
        #: samples whose swing-up (or settle) voltage raised or was no finite number (0 V)
        self.swing_up_faults = 0
        self.last_swing_up_fault = ''
        self.phase: str | None = None
        self.last_u_law = 0.0
        self._last_e: State | None = None
        self.watch = PhaseWatch()
        self._last_t: float | None = None
        self.catches = 0
        self.falls = 0
        self.attempts = 0
        self.timeouts = 0
        self._swing_started = 0.0
        #: swing_up_method -> its swing-up, built when first named (LawSpecError here if
        #: the settings' one does not build)
        self._strategies: dict[str, SwingUp] = {}
        method = self.settings.swing_up_method
        self._strategies[method] = build_swing_up(method, self.settings, self.gains.q_ref[0],
                                                  params)
        self._capture: PflCapture | None = None
        self._capture_until = 0.0

    # ----------------------------------------------------------------------- settings
    def configure(self, **changes: object) -> None:
        """Change settings by name; raises ValueError (changing nothing) on a bad value,
        a balance law that does not build included. `prepare` and `commit` in one."""
        self.commit(self.prepare(**changes)())

    def prepare(self, **changes: object) -> Callable[[], Reconfiguration]:
        """A change of settings by name, made ready in two steps: the names and values are
        checked at once (ValueError, changing nothing); the job returned does the work
        they need (new gains, a balance law designed or built again) and may run on
        another thread, for it changes nothing of this supervisor; `commit` puts its
        result in force. The job raises ValueError if the law does not build or refuses
        its new parameters (a law of one's own may take long for either; see
        docs/controllers.md)."""
        unknown = set(changes) - {f.name for f in fields(SupervisorSettings)}
        if unknown:
            raise ValueError(f'unknown supervisor setting(s): {sorted(unknown)}')
        old = self.settings
        new = settings_with(changes, old)
        values = new.law_values()
        regain = (new.gain_source, new.target_q1) != (old.gain_source, old.target_q1)
        rebuild = regain or new.integrator_mode != old.integrator_mode
        changed = {k: v for k, v in values.items() if v != self._law_values.get(k)}
        running = None
        if not rebuild and changed and getattr(self.law, 'set_parameters', None) is not None:
            try:  # the law takes its new values itself, keeping its state, in a copy
                running = copy.deepcopy(self.law)
            except Exception:  # noqa: BLE001 - a law of one's own may not copy: built anew
                running = None
        gains, context, params, dt = self.gains, self._context, self.params, self.sample_period
        method = new.swing_up_method
        new_method = None if method in self._strategies else method

        def job() -> Reconfiguration:
            g, c = gains, context
            if regain:
                g = gains_for(new.gain_source, new.target_q1, params)
                c = make_context(g, params, dt)
            law = None
            if rebuild or (changed and (running is None
                                        or not running.set_parameters(**changed))):
                law = build_law(new.integrator_mode, c, values)
            elif changed:
                law = running
            swing_up = (None if new_method is None
                        else build_swing_up(new_method, new, g.q_ref[0], params))
            return Reconfiguration(old, new, g, c, values, law, swing_up)
        return job

    def commit(self, change: Reconfiguration) -> None:
        """Put a prepared change in force (quick: the work was done by `prepare`'s job),
        e.g. at a sample boundary; while balancing the new law's state is matched to the
        last output. ValueError (changing nothing) if the settings changed since it was
        prepared."""
        if change.based_on is not self.settings:
            raise ValueError('the settings changed since this change was prepared')
        self.settings, self.gains = change.settings, change.gains
        self._context, self._law_values = change.context, change.values
        if change.law is not None:
            self._install(change.law)
        if change.swing_up is not None:
            self._strategies.setdefault(change.settings.swing_up_method, change.swing_up)
        for strategy in self._strategies.values():
            strategy.reconfigure(change.settings, change.gains.q_ref[0], self.attempts)

    @property
    def swing_up(self) -> SwingUp:
        """The swing-up of the settings' swing_up_method (swing_up_api.py)."""
        return self._strategies[self.settings.swing_up_method]

    def _start_swing_up(self, t: float) -> None:
        """Begin a swing-up at t [s] (the strategy may change after a timeout)."""
        self.phase = SWING_UP
        self._swing_started = t
        self.swing_up.start(self.attempts)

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

    def _swing_up_failed(self, err: Exception) -> float:
        """The swing-up raised or gave no finite number: 0 V for this sample, counted."""
        self.swing_up_faults += 1
        self.last_swing_up_fault = (f'{self.settings.swing_up_method}: {type(err).__name__}: '
                                    f'{err}')
        return 0.0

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
        self.watch.enter_settle()
        self.swing_up.begin_settle()

    def _fallen(self, x: State) -> bool:
        return upright_error(x[0], x[2]) > self.settings.fall_angle

    def _settled(self, t: float, x: State) -> bool:
        swing_up = self.swing_up
        rested = self.watch.rested(t, x, self.settings.settle_time, swing_up.link2_must_rest)
        return rested and swing_up.ready_to_swing(x)

    @property
    def warning(self) -> str:
        """What the supervisor has waited for too long, at its last sample ('' if
        nothing): a settle past its bound, or swing-ups that keep missing."""
        t = self._last_t
        return '' if t is None else self.watch.warning(t, self.phase == SETTLE)

    def update(self, t: float, x: Sequence[float]) -> Command:
        """Command for the sample at time t [s] from the estimate x: (4,)."""
        voltage, u, d, state = self.step(t, x)
        assert self.phase is not None, 'a step sets the phase'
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
        swing_up = self._strategies[s.swing_up_method]
        last_t = self._last_t
        dt = 0.0 if last_t is None else max(t - last_t, 0.0)
        self._last_t = t
        if swing_up.advances:
            swing_up.advance(x, dt)
        if self.phase is None:
            self.phase = (SWING_UP if hanging_still(x) or swing_up.in_catch_window(x)
                          else SETTLE)
            self._swing_started = t
            if self.phase == SETTLE:
                self._enter_settle()
        if self.phase == BALANCE and self._fallen(x):
            self.falls += 1
            if self.watch.fell(t):
                swing_up.missed(True)
            self._enter_settle()
        if self.phase == SETTLE and self._settled(t, x):
            self._start_swing_up(t)
        if self.phase == SWING_UP and t - self._swing_started > s.swing_up_timeout:
            self.timeouts += 1
            self.attempts += 1
            self.watch.timed_out(s.swing_up_timeout)
            swing_up.missed(False)
            self._enter_settle()  # not caught in time: settle, then try again, changed
        if self.phase == SWING_UP and swing_up.in_catch_window(x):
            self.phase = BALANCE
            self.catches += 1
            self.watch.caught(t, t > self._swing_started)
            try:
                self._set_law(self._new_law())
            except ValueError as err:
                return self._law_failed(err)
            self._capture = None
            held = swing_up.capture(t)
            if held is not None:
                self._capture, self._capture_until = held
        phase = self.phase
        if phase == BALANCE:
            if self.watch.misses:
                self.watch.balancing(t)
            e = self.balance_error(x)
            capture = self._capture
            if capture is not None and t >= self._capture_until:
                capture = self._capture = None  # hand over without a jump in the voltage
                self.law.match_output(self.last_u_law, e)
            self._last_e = e
            state: dict[str, float]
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
            try:
                u = (swing_up.voltage(x, dt) if phase == SWING_UP
                     else swing_up.settle_voltage(x, dt))
                if type(u) is not float or u - u != 0.0:  # not a finite float
                    u = finite_output(u)
            except Exception as err:  # noqa: BLE001 - a user's swing-up may raise anything
                u = self._swing_up_failed(err)
            d = s.disturbance_voltage if s.disturbance_in_swing_up else 0.0
            state = _NO_STATE
        self.last_u_law = u
        return u + d, u, d, state
