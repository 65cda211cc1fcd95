"""Swing-up by partial feedback linearisation of link 1 (docs/design.md).

    tau = d11bar v + h1bar + phi1bar,     v = kp (q1_ref - q1) - kd q1dot
    d11bar = d11 - d12^2 / d22,  h1bar = h1 - d12 h2 / d22,  phi1bar = phi1 - d12 phi2 / d22

with h = C(q, qdot) qdot and phi = g(q) of the nominal model. Link 1 then follows a
second-order reference response and link 2 swings freely; the supervisor switches to a
balance law when the state enters the catch window (`pfl_voltage`, the thesis method).

For a rig that is not ideal (docs/swing-up.md): `LinkOneDisturbance` (input-error observer
on the linearised link 1), `EnergySwingUp` (link-2 energy pumping and the settle brake)
and `PflCapture` (the catch law on the linearised arm). Plain floats per sample.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from pendubot_model.model import (
    NOMINAL,
    PendubotParams,
    dynamics_terms,
    link2_pendulum,
    link2_tilt,
    upright_error,
    wrap_angle,
)
from pendubot_model.portable_linalg import place_single_input


@dataclass(frozen=True)
class SwingUpGains:
    """kp [1/s^2], kd [1/s] of the link-1 reference response (both > 0)."""

    kp: float = 60.0
    kd: float = 9.0

    def __post_init__(self) -> None:
        for name in ('kp', 'kd'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'swing-up gain {name} must be positive, got {value!r}')


def pfl_voltage(x: tuple[float, float, float, float] | list[float], q1_ref: float,
                gains: SwingUpGains, params: PendubotParams = NOMINAL) -> float:
    """Motor voltage [V] that makes link 1 follow q1'' = kp (q1_ref - q1) - kd q1dot.

    x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s; q1_ref [rad]. The q1 error is wrapped,
    so link 1 takes the short way round.
    """
    d11bar, h1bar, phi1bar = pfl_parts(x, params)
    v = gains.kp * wrap_angle(q1_ref - x[0]) - gains.kd * x[1]
    return d11bar * v + h1bar + phi1bar


def pfl_parts(x: tuple[float, float, float, float] | list[float],
              params: PendubotParams = NOMINAL) -> tuple[float, float, float]:
    """(d11bar, h1bar, phi1bar) of the nominal model at x: (4,) [rad, rad/s]: the motor
    voltage for link-1 acceleration v is d11bar v + h1bar + phi1bar [V s^2/rad, V, V]."""
    d11, d12, d22, h1, h2, g1, g12 = dynamics_terms(x[0], x[1], x[2], x[3], params)
    phi1 = g1 + g12
    phi2 = g12
    r = d12 / d22
    return d11 - d12 * r, h1 - r * h2, phi1 - r * phi2


def pfl_terms(x: tuple[float, float, float, float] | list[float],
              params: PendubotParams = NOMINAL) -> tuple[float, float]:
    """(d11bar, h1bar + phi1bar) at x: the motor voltage for link-1 acceleration v is
    d11bar v + (h1bar + phi1bar) (nominal model) [V s^2/rad, V]."""
    d11bar, h1bar, phi1bar = pfl_parts(x, params)
    return d11bar, h1bar + phi1bar


def pfl_torque(x: tuple[float, float, float, float] | list[float], v: float,
               params: PendubotParams = NOMINAL) -> float:
    """Motor voltage [V] that gives link 1 the acceleration v [rad/s^2] (nominal model)."""
    gain, rest = pfl_terms(x, params)
    return gain * v + rest


class LinkOneDisturbance:
    """Input-error observer on the feedback-linearised link 1 [rad/s^2].

    With q1'' = v + d (d: what the nominal model misses, e.g. a disturbance voltage,
    friction or wrong parameters, divided by d11bar), xi' = v + d_hat and
    d_hat = L (q1dot - xi) give d_hat' = L (d - d_hat): d_hat follows d with time
    constant 1/L [s]. `command` applies v - d_hat, so link 1 sees the v asked for.
    """

    def __init__(self, bandwidth: float = 30.0) -> None:
        self.bandwidth = bandwidth
        self.xi: float | None = None
        self.d_hat = 0.0
        self.v_last = 0.0

    def advance(self, q1dot: float, dt: float) -> float:
        """Advance by dt [s] to the estimate q1dot [rad/s]; return d_hat [rad/s^2]."""
        if self.xi is None:
            self.xi = q1dot
        else:
            self.xi += (self.v_last + self.d_hat) * dt
        self.d_hat = self.bandwidth * (q1dot - self.xi)
        return self.d_hat

    def command(self, x: tuple[float, float, float, float] | list[float], v: float,
                params: PendubotParams, limit: float) -> float:
        """Voltage [V] for link-1 acceleration v [rad/s^2] with d_hat removed, |V| <= limit."""
        voltage, self.v_last = limited_pfl(x, v - self.d_hat, params, limit)
        return voltage


def limited_pfl(x: tuple[float, float, float, float] | list[float], v: float,
                params: PendubotParams, limit: float) -> tuple[float, float]:
    """(voltage [V], applied v [rad/s^2]): v clipped so that |voltage| <= limit."""
    gain, rest = pfl_terms(x, params)
    v = min(max(v, (-limit - rest) / gain), (limit - rest) / gain)
    return gain * v + rest, v


def link2_energy(x: tuple[float, float, float, float] | list[float],
                 params: PendubotParams = NOMINAL) -> float:
    """Energy of link 2 as a pendulum about the elbow [V rad]: th2 (q1dot + q2dot)^2 / 2
    + th5 g0 sin(q1 + q2); th5 g0 upright and at rest, -th5 g0 hanging at rest."""
    w = x[1] + x[3]
    return 0.5 * params.th2 * w * w + params.th5 * params.g0 * math.sin(x[0] + x[2])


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
    [rad^2] so the estimate starts there; the swing itself then moves it.
    """

    def __init__(self, a0: float, b0: float, window: int = 25, prior: float = 0.5,
                 dead_zone: float = 0.0) -> None:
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
    [rad] of upright."""

    kp: float = 60.0
    kd: float = 9.0
    ke: float = 400.0
    a_max: float = 150.0
    energy_ratio: float = 1.0
    coast_angle: float = 0.6
    apex_gain: float = 0.0
    apex_window: float = 1.0

    def __post_init__(self) -> None:
        for f in ('kp', 'kd', 'ke', 'a_max', 'energy_ratio', 'coast_angle', 'apex_gain',
                  'apex_window'):
            value = getattr(self, f)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'energy swing-up gain {f} must be >= 0, got {value!r}')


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
        """Settling [V]: the brake kp wrap(-pi/2 - q1) - kd q1dot [V/rad, V s/rad] with
        the observed input error removed, so the arm comes to hang straight down (not
        where a disturbance would hold it). The brake only takes energy out of link 1's
        motion, whatever link 2 does, so a spinning arm stops."""
        gain, rest = pfl_terms(x, self.params)
        brake = kp * wrap_angle(-math.pi / 2 - x[0]) - kd * x[1]
        return self.dob.command(x, (brake - rest) / gain, self.params,
                                0.9 * self.params.voltage_limit)


#: Closed-loop poles [1/s] of the capture law (link-1 error, its rate, link-2 tilt, its
#: rate, link-1 error integral).
CAPTURE_POLES = (-2.0, -3.0, -6.0, -9.0, -12.0)


class PflCapture:
    """Catch law on the feedback-linearised arm: a large basin for the moment of the catch.

    With link 1 collocated (q1'' = v, pfl_torque), the link-2 tilt from upright
    phi = q1 + q2 - pi/2 obeys phi'' = -(th3/th2) cos(q2) v - (th3/th2) sin(q2) q1dot^2
    + (th5 g0/th2) sin(phi). Linearised at the target this is, with z' = e1,

        d/dt [e1, q1dot, phi, phidot, z] = A [..] + [0, 1, 0, b, 0] v,
        b = -(th3/th2) cos(q2_ref),  A: e1' = q1dot, phi'' = (th5 g0/th2) phi, z' = e1

    and v = -K [e1, q1dot, phi, phidot, z] places CAPTURE_POLES (Ackermann, at set-up).
    Only the upright tilt is linearised (link 1 is exact), and the integral removes a
    constant input error, so it holds states the linear balance laws at the voltage limit
    lose; the supervisor hands over to the selected balance law once it has settled.
    """

    def __init__(self, q1_ref: float, params: PendubotParams = NOMINAL,
                 poles: tuple[float, ...] = CAPTURE_POLES,
                 dob: LinkOneDisturbance | None = None,
                 link2: tuple[float, float] | None = None) -> None:
        """link2: (a, b) = (th5 g0 / th2 [1/s^2], th3 / th2) to design for, e.g. from
        LinkTwoEstimate; the nominal model's if None."""
        p = params
        self.dob = dob if dob is not None else LinkOneDisturbance()
        self.q1_ref = q1_ref
        self.params = params
        q2_ref = math.pi / 2 - q1_ref
        a, b2 = link2 if link2 is not None else (link2_pendulum(p), p.th3 / p.th2)
        b = -b2 * math.cos(q2_ref)
        A = [[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0],
             [0.0, 0.0, a, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.0]]
        self.K = tuple(place_single_input(A, [0.0, 1.0, 0.0, b, 0.0], poles))
        self.z = 0.0

    def voltage(self, x: tuple[float, float, float, float] | list[float], dt: float) -> float:
        """Motor voltage [V] for estimate x: (4,) after a step dt [s] (0 on the first)."""
        e1 = wrap_angle(x[0] - self.q1_ref)
        self.z += e1 * dt
        s = (e1, x[1], link2_tilt(x[0], x[2]), x[1] + x[3], self.z)
        K = self.K
        v = -(K[0] * s[0] + K[1] * s[1] + K[2] * s[2] + K[3] * s[3] + K[4] * s[4])
        return self.dob.command(x, v, self.params, 0.9 * self.params.voltage_limit)
