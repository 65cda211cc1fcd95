"""Pendubot rigid-body model: the one nominal model the whole lab imports.

State order everywhere: ``x = (q1, q1dot, q2, q2dot)`` in rad, rad/s.
``q1`` is link 1 from the horizontal (counter-clockwise positive), ``q2`` is link 2
relative to link 1. Hanging straight down is ``q1 = -pi/2, q2 = 0``; link 2 upright is
``q1 + q2 = pi/2``.

Equations of motion ``D(q) qddot + C(q, qdot) qdot + g(q) = [tau, 0]`` with the
identified parameters th1..th5 (docs/design.md; th2 = 0.0106, not the 0.016 of the thesis
text). The
input ``tau`` is the amplifier command in volts (unit gain), saturated at
``voltage_limit``. Optional viscous and Coulomb friction act on each joint and default
to zero, as in the thesis model.

The hot path (`accelerations`, `rk4_step`) works on plain floats: for a 2x2 system that
is several times faster than numpy and keeps the in-process loop fast. The per-sample
loops take theirs from `accelerations_of` and `rk4_stepper`: the same arithmetic in the
same order (the same bits), with the parameters' constants looked up once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
import math
from typing import Any

import numpy as np

from .kernels import frictionless_accelerations, frictionless_rk4

HANGING = (-math.pi / 2, 0.0)
THESIS_TARGET_Q1 = math.radians(75.0)
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_HALF_PI = math.pi / 2
#: f(q1, q1dot, q2, q2dot, tau) -> (q1ddot, q2ddot) [rad/s^2], see `accelerations_of`.
AccelerationFunction = Callable[[float, float, float, float, float], tuple[float, float]]
#: f(q1, q1dot, q2, q2dot, tau) -> the state one step later, see `rk4_stepper`.
StepFunction = Callable[[float, float, float, float, float],
                        tuple[float, float, float, float]]


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    return value


@dataclass(frozen=True)
class PendubotParams:
    """Physical parameters of the arm and its amplifier.

    th1..th5: inertia/mass parameters [kg m^2, kg m]; g0: gravity [m/s^2];
    voltage_limit: amplifier saturation [V] (> 0); viscous: (2,) joint viscous friction
    [V s/rad on joint 1, N m s/rad-equivalent on joint 2]; coulomb: (2,) Coulomb friction
    magnitudes in the same units as the torques; static: (2,) break-away (stiction)
    torques, the same units: a still joint stays still while the torque it needs to stay
    still is at most max(static, coulomb). With Coulomb or static friction the plant
    integrates stick-slip (pendubot_sim.friction); `accelerations` keeps the smooth
    viscous/Coulomb terms for a moving arm.
    """

    th1: float = 0.0308
    th2: float = 0.0106
    th3: float = 0.0095
    th4: float = 0.2087
    th5: float = 0.0630
    g0: float = 9.81
    voltage_limit: float = 10.0
    viscous: tuple[float, float] = (0.0, 0.0)
    coulomb: tuple[float, float] = (0.0, 0.0)
    static: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ('th1', 'th2', 'th3', 'th4', 'th5', 'g0', 'voltage_limit'):
            if not _finite(name, getattr(self, name)) > 0.0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)!r}')
        for name in ('viscous', 'coulomb', 'static'):
            values = tuple(_finite(name, v) for v in getattr(self, name))
            if len(values) != 2 or min(values) < 0.0:
                raise ValueError(f'{name} must be two non-negative numbers, got {values!r}')
            object.__setattr__(self, name, values)
        if self.th1 * self.th2 <= self.th3 ** 2:
            raise ValueError('th1 * th2 must exceed th3**2 (positive definite inertia)')

    def with_changes(self, **changes: Any) -> PendubotParams:
        """Return a copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def scaled(self, th_scale: tuple[float, ...]) -> PendubotParams:
        """A copy with th1..th5 multiplied by th_scale: (5,) positive factors."""
        scale = tuple(_finite('th_scale', s) for s in th_scale)
        if len(scale) != 5 or min(scale) <= 0.0:
            raise ValueError(f'th_scale must be five positive numbers, got {th_scale!r}')
        return self.with_changes(**{f'th{i + 1}': getattr(self, f'th{i + 1}') * scale[i]
                                    for i in range(5)})

    @property
    def sticks(self) -> bool:
        """True if a joint has Coulomb or static friction (stick-slip integration)."""
        return self.coulomb != (0.0, 0.0) or self.static != (0.0, 0.0)


NOMINAL = PendubotParams()


def mass_matrix(q1: float, q2: float, p: PendubotParams = NOMINAL) -> np.ndarray:
    """Inertia matrix D(q): (2, 2)."""
    c2 = math.cos(q2)
    d12 = p.th2 + p.th3 * c2
    return np.array([[p.th1 + p.th2 + 2.0 * p.th3 * c2, d12], [d12, p.th2]])


def coriolis_matrix(x: np.ndarray, p: PendubotParams = NOMINAL) -> np.ndarray:
    """C(q, qdot): (2, 2), so that the Coriolis/centrifugal torques are C @ qdot."""
    q1dot, q2, q2dot = x[1], x[2], x[3]
    s2 = p.th3 * math.sin(q2)
    return np.array([[-s2 * q2dot, -s2 * (q1dot + q2dot)], [s2 * q1dot, 0.0]])


def gravity_vector(q1: float, q2: float, p: PendubotParams = NOMINAL) -> np.ndarray:
    """g(q): (2,) gravity torques [V]."""
    c12 = p.th5 * p.g0 * math.cos(q1 + q2)
    return np.array([p.th4 * p.g0 * math.cos(q1) + c12, c12])


def friction_torques(q1dot: float, q2dot: float, p: PendubotParams) -> tuple[float, float]:
    """Friction torques (2,) opposing the joint velocities (zero by default)."""
    f1 = p.viscous[0] * q1dot + p.coulomb[0] * math.copysign(1.0, q1dot) * (q1dot != 0.0)
    f2 = p.viscous[1] * q2dot + p.coulomb[1] * math.copysign(1.0, q2dot) * (q2dot != 0.0)
    return f1, f2


def dynamics_terms(q1: float, q1dot: float, q2: float, q2dot: float,
                   p: PendubotParams = NOMINAL
                   ) -> tuple[float, float, float, float, float, float, float]:
    """(d11, d12, d22, h1, h2, g1, g12) of the equations of motion at one state, in plain
    floats: D(q) = [[d11, d12], [d12, d22]], the Coriolis/centrifugal torques
    C(q, qdot) qdot = (h1, h2) [V], and gravity g(q) = (g1 + g12, g12) [V] with link 1's
    own term g1 = th4 g0 cos q1 and g12 = th5 g0 cos(q1 + q2). Angles rad, rates rad/s.
    The dynamics read D qddot + C qdot + g = (tau, 0) (friction apart)."""
    c2 = math.cos(q2)
    s2 = p.th3 * math.sin(q2)
    d11 = p.th1 + p.th2 + 2.0 * p.th3 * c2
    d12 = p.th2 + p.th3 * c2
    d22 = p.th2
    h1 = -s2 * q2dot * (2.0 * q1dot + q2dot)
    h2 = s2 * q1dot * q1dot
    g1 = p.th4 * p.g0 * math.cos(q1)
    g12 = p.th5 * p.g0 * math.cos(q1 + q2)
    return d11, d12, d22, h1, h2, g1, g12


def accelerations(
    q1: float, q1dot: float, q2: float, q2dot: float, tau: float, p: PendubotParams = NOMINAL
) -> tuple[float, float]:
    """Joint accelerations (q1ddot, q2ddot) [rad/s^2] for motor torque ``tau`` [V]."""
    d11, d12, d22, h1, h2, g1, g12 = dynamics_terms(q1, q1dot, q2, q2dot, p)
    # Right-hand side [tau, 0] - C qdot - g - friction.
    r1 = tau - h1 - g1 - g12
    r2 = -h2 - g12
    if p.viscous != (0.0, 0.0) or p.coulomb != (0.0, 0.0):
        f1, f2 = friction_torques(q1dot, q2dot, p)
        r1 -= f1
        r2 -= f2
    det = d11 * d22 - d12 * d12
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det


def accelerations_of(p: PendubotParams = NOMINAL) -> AccelerationFunction:
    """`accelerations` with ``p`` bound: f(q1, q1dot, q2, q2dot, tau) -> (q1ddot, q2ddot)
    [rad/s^2] for angles [rad], rates [rad/s] and torque [V].

    The same operations in the same order as `accelerations` (the same bits), with the
    constants of ``p`` (th1 + th2, 2 th3, th4 g0, th5 g0: the products `dynamics_terms`
    forms first) taken once (`pendubot_model.kernels`); with friction it is `accelerations`
    itself.
    """
    if p.viscous != (0.0, 0.0) or p.coulomb != (0.0, 0.0):
        def with_friction(q1: float, q1dot: float, q2: float, q2dot: float,
                          tau: float) -> tuple[float, float]:
            return accelerations(q1, q1dot, q2, q2dot, tau, p)
        return with_friction
    return frictionless_accelerations((p.th1, p.th2, p.th3, p.th4, p.th5), p.g0)


def state_derivative(x: np.ndarray, tau: float, p: PendubotParams = NOMINAL) -> np.ndarray:
    """xdot: (4,) for state x: (4,) [q1, q1dot, q2, q2dot] and torque tau [V]."""
    a1, a2 = accelerations(x[0], x[1], x[2], x[3], tau, p)
    return np.array([x[1], a1, x[3], a2])


def saturate_voltage(voltage: float, p: PendubotParams = NOMINAL) -> float:
    """Amplifier output [V]: the command clipped to +/- voltage_limit."""
    return min(max(voltage, -p.voltage_limit), p.voltage_limit)


def rk4_step(
    x: tuple[float, float, float, float], tau: float, dt: float, p: PendubotParams = NOMINAL,
    substeps: int = 1,
) -> tuple[float, float, float, float]:
    """Advance state x (q1, q1dot, q2, q2dot) by dt [s] with tau [V] held (zero-order hold).

    Classical RK4 with ``substeps`` equal sub-steps; returns the new state as a tuple.
    """
    h = dt / substeps
    q1, w1, q2, w2 = x
    for _ in range(substeps):
        a1, b1 = accelerations(q1, w1, q2, w2, tau, p)
        a2, b2 = accelerations(q1 + 0.5 * h * w1, w1 + 0.5 * h * a1,
                               q2 + 0.5 * h * w2, w2 + 0.5 * h * b1, tau, p)
        w1b, w2b = w1 + 0.5 * h * a1, w2 + 0.5 * h * b1
        a3, b3 = accelerations(q1 + 0.5 * h * w1b, w1 + 0.5 * h * a2,
                               q2 + 0.5 * h * w2b, w2 + 0.5 * h * b2, tau, p)
        w1c, w2c = w1 + 0.5 * h * a2, w2 + 0.5 * h * b2
        a4, b4 = accelerations(q1 + h * w1c, w1 + h * a3, q2 + h * w2c, w2 + h * b3, tau, p)
        w1d, w2d = w1 + h * a3, w2 + h * b3
        q1 += h / 6.0 * (w1 + 2.0 * w1b + 2.0 * w1c + w1d)
        q2 += h / 6.0 * (w2 + 2.0 * w2b + 2.0 * w2c + w2d)
        w1 += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        w2 += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return q1, w1, q2, w2


def rk4_stepper(p: PendubotParams, dt: float, substeps: int = 1) -> StepFunction:
    """`rk4_step` with ``p``, ``dt`` [s] and ``substeps`` bound: f(q1, q1dot, q2, q2dot,
    tau) -> (q1, q1dot, q2, q2dot) after dt with tau [V] held.

    The same operations in the same order as `rk4_step` (the same bits); h / 2 and h / 6
    are formed once, as `rk4_step` forms them first in each product. Without friction, the
    accelerations are written out at each stage (`pendubot_model.kernels`).
    """
    if p.viscous == (0.0, 0.0) and p.coulomb == (0.0, 0.0):
        return frictionless_rk4((p.th1, p.th2, p.th3, p.th4, p.th5), p.g0, dt, substeps)
    acc = accelerations_of(p)
    h = dt / substeps
    hh = 0.5 * h
    h6 = h / 6.0
    steps = range(substeps)

    def step(q1: float, w1: float, q2: float, w2: float,
             tau: float) -> tuple[float, float, float, float]:
        for _ in steps:
            a1, b1 = acc(q1, w1, q2, w2, tau)
            w1b = w1 + hh * a1
            w2b = w2 + hh * b1
            a2, b2 = acc(q1 + hh * w1, w1b, q2 + hh * w2, w2b, tau)
            w1c = w1 + hh * a2
            w2c = w2 + hh * b2
            a3, b3 = acc(q1 + hh * w1b, w1c, q2 + hh * w2b, w2c, tau)
            w1d = w1 + h * a3
            w2d = w2 + h * b3
            a4, b4 = acc(q1 + h * w1c, w1d, q2 + h * w2c, w2d, tau)
            q1 += h6 * (w1 + 2.0 * w1b + 2.0 * w1c + w1d)
            q2 += h6 * (w2 + 2.0 * w2b + 2.0 * w2c + w2d)
            w1 += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            w2 += h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        return q1, w1, q2, w2
    return step


def energy(x: np.ndarray, p: PendubotParams = NOMINAL) -> float:
    """Total mechanical energy [J-equivalent, V rad] of state x: (4,); zero at q = (0, 0)."""
    qdot = np.array([x[1], x[3]])
    kinetic = 0.5 * qdot @ mass_matrix(x[0], x[2], p) @ qdot
    potential = p.g0 * (p.th4 * math.sin(x[0]) + p.th5 * math.sin(x[0] + x[2]))
    return float(kinetic + potential)


@dataclass(frozen=True)
class Equilibrium:
    """A point of the upright equilibrium manifold q1 + q2 = pi/2.

    q: (2,) joint angles [rad]; voltage: holding torque u_e = th4 g0 cos q1 [V].
    """

    q1: float
    q2: float
    voltage: float
    x: np.ndarray = field(repr=False)


def upright_equilibrium(q1: float, p: PendubotParams = NOMINAL) -> Equilibrium:
    """The equilibrium with link 2 upright and link 1 at ``q1`` [rad]."""
    q1 = _finite('q1', q1)
    q2 = math.pi / 2 - q1
    return Equilibrium(q1, q2, p.th4 * p.g0 * math.cos(q1), np.array([q1, 0.0, q2, 0.0]))


def linearise(
    x0: np.ndarray, u0: float, p: PendubotParams = NOMINAL, step: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians (A: (4, 4), B: (4,)) of the dynamics at (x0, u0), by central differences."""
    x0 = np.asarray(x0, dtype=float)
    A = np.empty((4, 4))
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = step
        A[:, j] = (state_derivative(x0 + dx, u0, p) - state_derivative(x0 - dx, u0, p)) / (
            2 * step)
    B = (state_derivative(x0, u0 + step, p) - state_derivative(x0, u0 - step, p)) / (2 * step)
    return A, B


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    wrapped = (angle + _PI) % _TWO_PI - _PI
    return -_PI if wrapped >= _PI else wrapped


def link2_tilt(q1: float, q2: float) -> float:
    """Link 2's absolute angle from upright, q1 + q2 - pi/2 wrapped to [-pi, pi) [rad]
    (q1, q2 [rad]); positive is counter-clockwise of upright."""
    return wrap_angle(q1 + q2 - _HALF_PI)


def upright_error(q1: float, q2: float) -> float:
    """How far link 2 is from upright, |`link2_tilt`| in [0, pi] [rad]; nan for nan."""
    return abs(wrap_angle(q1 + q2 - _HALF_PI))  # |link2_tilt|, one call less


def link2_pendulum(p: PendubotParams = NOMINAL) -> float:
    """a = th5 g0 / th2 [1/s^2]: link 2 as a pendulum about the elbow, its small swings
    hanging at sqrt(a) rad/s and its tilt from upright growing at sqrt(a) 1/s."""
    return p.th5 * p.g0 / p.th2
