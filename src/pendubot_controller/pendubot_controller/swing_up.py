"""Swing-up by partial feedback linearisation of link 1 (spec section 6).

    tau = d11bar v + h1bar + phi1bar,     v = kp (q1_ref - q1) - kd q1dot
    d11bar = d11 - d12^2 / d22,  h1bar = h1 - d12 h2 / d22,  phi1bar = phi1 - d12 phi2 / d22

with h = C(q, qdot) qdot and phi = g(q) of the nominal model. Link 1 then follows a
second-order reference response and link 2 swings freely; the supervisor switches to a
balance law when the state enters the catch window.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from pendubot_sim.model import NOMINAL, PendubotParams, wrap_angle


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
