"""The energy swing-up (``swing_up_method = 'energy'``, docs/swing-up.md): for a rig that
is not ideal.

Link 1 is feedback-linearised (shared.py) and held on the target by a PD while link 2's
energy is pumped towards upright; the input-error observer on link 1 (shared.py) removes
what the nominal model misses, `LinkTwoEstimate` learns link 2 from its swings, and the
catch (capture.py) is made in the capture law's basin and held by the capture law for
``capture_time``. A swing-up not caught within ``swing_up_timeout`` settles (a brake on
link 1) and is retried with another energy target. States x: (4,) [q1, q1dot, q2, q2dot]
in rad, rad/s; times t, dt in s; voltages in V. Plain floats per sample.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from pendubot_controller.settings import SupervisorSettings
from pendubot_controller.swing_up.capture import PflCapture, in_capture_basin
from pendubot_controller.swing_up.shared import (
    LinkOneDisturbance,
    State,
    check_settings_fields,
    from_setting,
    link2_energy,
    setting_range,
    settle_brake,
)
from pendubot_controller.swing_up_api import SwingUp
from pendubot_model.model import (
    NOMINAL,
    PendubotParams,
    link2_pendulum,
    link2_tilt,
    upright_error,
    wrap_angle,
)


def _dead_zone(value: float, nominal: float, dead_zone: float) -> float:
    """value moved towards nominal by dead_zone * nominal (not past it), kept within
    +-30 % of nominal: the model stands until the data say it is off by more."""
    d = value - nominal
    d = math.copysign(max(abs(d) - dead_zone * nominal, 0.0), d)
    return nominal + min(max(d, -0.3 * nominal), 0.3 * nominal)


class LinkTwoEstimate:
    """Least-squares estimate of link 2's a = th5 g0 / th2 [1/s^2] and b = th3 / th2 [-].

    Link 2 obeys w' = -a cos(theta) - b (cos(q2) q1'' + sin(q2) q1dot^2), theta = q1 + q2,
    w = q1dot + q2dot; over a window [t0, t1] of ``window`` samples this is, without
    differentiating a measurement,

        a (sin theta1 - sin theta0) + b I = -(w1^2 - w0^2) / 2,
        I = integral of w (cos(q2) q1'' + sin(q2) q1dot^2) dt

    (q1'' is the link-1 acceleration asked of the feedback linearisation). The windows'
    normal equations are summed with a prior at the nominal (a0, b0) of weight ``prior``
    [rad^2] so the estimate starts there; the swing itself then moves it. ``dead_zone``
    (a fraction of the nominal): how far the estimate must be off before it moves the
    model (the energy swing-up's: 1 %).
    """

    def __init__(self, a0: float, b0: float, window: int = 25, prior: float = 0.5,
                 dead_zone: float = 0.01) -> None:
        self.a0, self.b0, self.window, self.prior = a0, b0, window, prior
        self.dead_zone = dead_zone
        self.a, self.b = a0, b0
        self._m = [prior, 0.0, prior]  # normal matrix [saa, sab, sbb]
        self._r = [prior * a0, prior * b0]
        self._start: tuple[float, float] | None = None
        self._integral = 0.0
        self._n = 0

    def advance(self, x: tuple[float, float, float, float] | list[float], q1acc: float,
                dt: float) -> None:
        """Add the sample x: (4,) [rad, rad/s] with link-1 acceleration q1acc [rad/s^2]
        after a step dt [s]."""
        w = x[1] + x[3]
        theta = x[0] + x[2]
        if self._start is None:
            self._start = (math.sin(theta), w)
            return
        self._integral += w * (math.cos(x[2]) * q1acc + math.sin(x[2]) * x[1] * x[1]) * dt
        self._n += 1
        if self._n < self.window:
            return
        s0, w0 = self._start
        ra, rb = math.sin(theta) - s0, self._integral
        y = -0.5 * (w * w - w0 * w0)
        m, r = self._m, self._r
        m[0] += ra * ra
        m[1] += ra * rb
        m[2] += rb * rb
        r[0] += ra * y
        r[1] += rb * y
        det = m[0] * m[2] - m[1] * m[1]
        if det > 0.0:
            a = (m[2] * r[0] - m[1] * r[1]) / det
            b = (m[0] * r[1] - m[1] * r[0]) / det
            # A 10 % error is what it is for; far outside, keep the model.
            self.a = _dead_zone(a, self.a0, self.dead_zone)
            self.b = _dead_zone(b, self.b0, self.dead_zone)
        self._start = (math.sin(theta), w)
        self._integral = 0.0
        self._n = 0


@dataclass(frozen=True)
class EnergyGains:
    """Energy swing-up: link 1 PD on the target (kp [1/s^2], kd [1/s]) plus energy
    pumping of link 2 (ke [1/(V rad s^2)], pump acceleration at most a_max [rad/s^2])
    towards ``energy_ratio`` times the upright energy th5 g0, off within coast_angle
    [rad] of upright; apex_gain: the energy-target correction at link 2's turning points
    within apex_window [rad] of upright (`EnergySwingUp`, 0: off).

    Every field but apex_window is a supervisor setting (swing_up_kp, swing_up_kd,
    swing_up_ke, swing_up_a_max, swing_up_energy, swing_up_coast, swing_up_apex_gain),
    whose default and range it takes.
    """

    kp: float = from_setting('swing_up_kp')
    kd: float = from_setting('swing_up_kd')
    ke: float = from_setting('swing_up_ke')
    a_max: float = from_setting('swing_up_a_max')
    energy_ratio: float = from_setting('swing_up_energy')
    coast_angle: float = from_setting('swing_up_coast')
    apex_gain: float = from_setting('swing_up_apex_gain')
    apex_window: float = 1.0

    def __post_init__(self) -> None:
        check_settings_fields(self)
        if not (math.isfinite(self.apex_window) and self.apex_window >= 0.0):
            raise ValueError(f'EnergyGains.apex_window must be >= 0, got {self.apex_window!r}')

    @classmethod
    def of(cls, settings: SupervisorSettings, energy_ratio: float) -> EnergyGains:
        """The gains of ``settings`` with the energy target ``energy_ratio`` (a retry's)."""
        s = settings
        return cls(s.swing_up_kp, s.swing_up_kd, s.swing_up_ke, s.swing_up_a_max,
                   energy_ratio, s.swing_up_coast, s.swing_up_apex_gain)


class EnergySwingUp:
    """Link 1 feedback-linearised, held on q1_ref by a PID; link 2 pumped to upright.

    With link 1 collocated (q1'' = v by PFL), the pendulum energy E2 of link 2 changes as
    dE2/dt = -th3 cos(q2) (q1dot + q2dot) q1'' - th3 sin(q2) q1dot^2 (q1dot + q2dot), so
    the pump v_E = ke (E2* - E2) (-(q1dot + q2dot) cos q2), clipped to +-a_max, raises E2
    towards E2* = energy_ratio th5 g0 and lowers it above; within coast_angle of upright
    it is off, so link 1 comes to rest on the target while link 2 rises. The input-error
    observer (LinkOneDisturbance) removes what the nominal model misses on link 1 (a
    disturbance voltage, friction, wrong parameters), so link 1 follows its PD response
    on any of these rigs.
    `settle_voltage` is the settle phase: a brake on link 1 that stops a spinning arm.
    """

    def __init__(self, q1_ref: float, gains: EnergyGains = EnergyGains(),
                 params: PendubotParams = NOMINAL,
                 dob: LinkOneDisturbance | None = None) -> None:
        """dob: the input-error observer to use (shared with the capture law), or a new
        one; the caller advances it once a sample."""
        self.q1_ref = q1_ref
        self.gains = gains
        self.params = params
        self.dob = dob if dob is not None else LinkOneDisturbance()
        self.estimate: LinkTwoEstimate | None = None
        #: Correction of energy_ratio from what link 2 did at the top (apex_gain > 0).
        self.trim = 0.0
        self._top: tuple[float, float] | None = None  # last (tilt, w) near the top

    def voltage(self, x: tuple[float, float, float, float] | list[float]) -> float:
        """Motor voltage [V] for estimate x: (4,) [rad, rad/s] (the caller has advanced
        the observer to this sample)."""
        g = self.gains
        p = self.params
        e = wrap_angle(self.q1_ref - x[0])
        pump = 0.0
        if g.apex_gain > 0.0:
            self._observe_top(x)
        if upright_error(x[0], x[2]) > g.coast_angle:
            if self.estimate is None:
                error = (g.energy_ratio + self.trim) * p.th5 * p.g0 - link2_energy(x, p)
            else:  # link 2's energy per th2 with the estimated a = th5 g0 / th2
                a = self.estimate.a
                w = x[1] + x[3]
                error = p.th2 * ((g.energy_ratio + self.trim) * a - 0.5 * w * w
                                 - a * math.sin(x[0] + x[2]))
            pump = g.ke * error * (-(x[1] + x[3]) * math.cos(x[2]))
            pump = min(max(pump, -g.a_max), g.a_max)
        return self.dob.command(x, g.kp * e - g.kd * x[1] + pump, p, 0.9 * p.voltage_limit)

    def _observe_top(self, x: tuple[float, float, float, float] | list[float]) -> None:
        """Energy error seen at the top: link 2 turning back at tilt phi from upright
        lacks about 1 - cos(phi) of its upright energy, link 2 passing upright at rate w
        has w^2 / (2 a) too much (a = th5 g0 / th2); trim moves by apex_gain times that."""
        g = self.gains
        phi = link2_tilt(x[0], x[2])
        w = x[1] + x[3]
        resting = abs(x[1]) < 1.5 and abs(wrap_angle(self.q1_ref - x[0])) < 0.3
        if abs(phi) > g.apex_window or not resting:  # only a free link 2 tells its energy
            self._top = None
            return
        if self._top is not None:
            phi0, w0 = self._top
            p = self.params
            a = self.estimate.a if self.estimate is not None else link2_pendulum(p)
            if w0 * w < 0.0 and w0 != 0.0:  # an apex short of upright
                self.trim += g.apex_gain * (1.0 - math.cos(phi))
            elif phi0 * phi < 0.0:  # passing over the top
                self.trim -= g.apex_gain * 0.5 * w * w / a
            self.trim = min(max(self.trim, -0.3), 0.3)
        self._top = (phi, w)

    def settle_voltage(self, x: tuple[float, float, float, float] | list[float],
                       kp: float, kd: float) -> float:
        """Settling [V]: `settle_brake` with this swing-up's input-error observer."""
        return settle_brake(x, kp, kd, self.dob, self.params)


class EnergyStrategy(SwingUp):
    """Energy pumping with retries and a capture law (docs/swing-up.md)."""

    advances = True

    def __init__(self, settings: SupervisorSettings, q1_ref: float,
                 params: PendubotParams) -> None:
        self.params = params
        self.dob = LinkOneDisturbance(settings.swing_up_dob)
        self.estimate = LinkTwoEstimate(link2_pendulum(params), params.th3 / params.th2)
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
        low, high = setting_range('swing_up_energy')
        ratio = min(max(s.swing_up_energy + offset, low), high)
        pump = EnergySwingUp(self.q1_ref, EnergyGains.of(s, ratio), self.params, self.dob)
        if self.pump is not None:
            pump.trim = self.pump.trim
        if s.swing_up_estimate:
            pump.estimate = self.estimate
        return pump

    def advance(self, x: State, dt: float) -> None:
        self.dob.advance(x[1], dt)

    def start(self, attempts: int) -> None:
        self.pump = self._make_pump(attempts)

    #: Only link 1 must rest before a swing-up (the supervisor's rest watch).
    link2_must_rest = False

    def ready_to_swing(self, x: State) -> bool:
        """Link 1 hanging (the supervisor judges whether it rests) with link 2 at most
        gently swinging (E2 below -0.8 th5 g0, about 37 deg): pumping starts from there as
        well."""
        p = self.params
        return (abs(wrap_angle(x[0] + math.pi / 2)) < 0.1
                and link2_energy(x, p) < -0.8 * p.th5 * p.g0)

    def begin_settle(self) -> None:
        """A settle begins (its observer runs on from the swing-up)."""

    def missed(self, overshot: bool) -> None:
        """A swing-up missed (a timeout retries with another energy target instead)."""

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
        pump = self.pump
        assert pump is not None, 'made by reconfigure in __init__'
        return pump.voltage(x)

    def settle_voltage(self, x: State, dt: float) -> float:
        s = self.settings
        pump = self.pump
        assert pump is not None, 'made by reconfigure in __init__'
        return pump.settle_voltage(x, s.settle_kp, s.settle_kd)
