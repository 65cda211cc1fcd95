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

from pendubot_sim.model import NOMINAL, PendubotParams, wrap_angle
from pendubot_sim.portable_linalg import place_single_input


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
    q1, w1, q2, w2 = x[0], x[1], x[2], x[3]
    p = params
    c2 = math.cos(q2)
    s2 = p.th3 * math.sin(q2)
    d11 = p.th1 + p.th2 + 2.0 * p.th3 * c2
    d12 = p.th2 + p.th3 * c2
    d22 = p.th2
    h1 = -s2 * w2 * (2.0 * w1 + w2)
    h2 = s2 * w1 * w1
    g12 = p.th5 * p.g0 * math.cos(q1 + q2)
    phi1 = p.th4 * p.g0 * math.cos(q1) + g12
    phi2 = g12
    v = gains.kp * wrap_angle(q1_ref - q1) - gains.kd * w1
    r = d12 / d22
    return (d11 - d12 * r) * v + (h1 - r * h2) + (phi1 - r * phi2)


def pfl_terms(x: tuple[float, float, float, float] | list[float],
              params: PendubotParams = NOMINAL) -> tuple[float, float]:
    """(d11bar, h1bar + phi1bar) at x: the motor voltage for link-1 acceleration v is
    d11bar v + (h1bar + phi1bar) (nominal model) [V s^2/rad, V]."""
    q1, w1, q2, w2 = x[0], x[1], x[2], x[3]
    p = params
    c2 = math.cos(q2)
    s2 = p.th3 * math.sin(q2)
    d11 = p.th1 + p.th2 + 2.0 * p.th3 * c2
    d12 = p.th2 + p.th3 * c2
    d22 = p.th2
    h1 = -s2 * w2 * (2.0 * w1 + w2)
    h2 = s2 * w1 * w1
    g12 = p.th5 * p.g0 * math.cos(q1 + q2)
    phi1 = p.th4 * p.g0 * math.cos(q1) + g12
    phi2 = g12
    r = d12 / d22
    return d11 - d12 * r, (h1 - r * h2) + (phi1 - r * phi2)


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

    def __post_init__(self) -> None:
        for f in ('kp', 'kd', 'ke', 'a_max', 'energy_ratio', 'coast_angle'):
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

    def voltage(self, x: tuple[float, float, float, float] | list[float]) -> float:
        """Motor voltage [V] for estimate x: (4,) [rad, rad/s] (the caller has advanced
        the observer to this sample)."""
        g = self.gains
        p = self.params
        e = wrap_angle(self.q1_ref - x[0])
        pump = 0.0
        if abs(wrap_angle(x[0] + x[2] - math.pi / 2)) > g.coast_angle:
            error = g.energy_ratio * p.th5 * p.g0 - link2_energy(x, p)
            pump = g.ke * error * (-(x[1] + x[3]) * math.cos(x[2]))
            pump = min(max(pump, -g.a_max), g.a_max)
        return self.dob.command(x, g.kp * e - g.kd * x[1] + pump, p, 0.9 * p.voltage_limit)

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
CAPTURE_POLES = (-3.0, -5.0, -7.0, -9.0, -11.0)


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
                 dob: LinkOneDisturbance | None = None) -> None:
        p = params
        self.dob = dob if dob is not None else LinkOneDisturbance()
        self.q1_ref = q1_ref
        self.params = params
        q2_ref = math.pi / 2 - q1_ref
        b = -(p.th3 / p.th2) * math.cos(q2_ref)
        a = p.th5 * p.g0 / p.th2
        A = [[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0],
             [0.0, 0.0, a, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.0]]
        self.K = tuple(place_single_input(A, [0.0, 1.0, 0.0, b, 0.0], poles))
        self.z = 0.0

    def voltage(self, x: tuple[float, float, float, float] | list[float], dt: float) -> float:
        """Motor voltage [V] for estimate x: (4,) after a step dt [s] (0 on the first)."""
        e1 = wrap_angle(x[0] - self.q1_ref)
        self.z += e1 * dt
        s = (e1, x[1], wrap_angle(x[0] + x[2] - math.pi / 2), x[1] + x[3], self.z)
        K = self.K
        v = -(K[0] * s[0] + K[1] * s[1] + K[2] * s[2] + K[3] * s[3] + K[4] * s[4])
        return self.dob.command(x, v, self.params, 0.9 * self.params.voltage_limit)
