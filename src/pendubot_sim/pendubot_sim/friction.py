"""Stick-slip integration of the arm with Coulomb and static (stiction) joint friction.

A joint with Coulomb magnitude ``Fc`` or break-away torque ``Fs`` (PendubotParams.coulomb,
.static; torque units, V) is either *slipping* or *stuck*:

- slipping: friction ``-Fc sign(qdot)`` with the sign fixed over one RK4 sub-step (the
  sign at its start), so each sub-step integrates smooth dynamics; a velocity that reaches
  or crosses zero within the sub-step is set to zero and the joint is stuck;
- stuck: velocity and acceleration are zero; friction supplies whatever torque keeps the
  joint still. At the start of each sub-step that torque is computed from the equations
  of motion (with the other joint's motion); if its magnitude exceeds
  ``max(Fs, Fc)`` the joint breaks away, slipping in the direction of the torque.

This is Karnopp's model with the zero-velocity band replaced by a sign change within a
sub-step (at most 1 ms); a joint that sticks takes an inelastic impulse that keeps the
other joint's generalised momentum. Viscous friction acts throughout. Plain floats only.
"""

from __future__ import annotations

import math

from pendubot_model.model import PendubotParams

State = tuple[float, float, float, float]


def _residuals(q1: float, w1: float, q2: float, w2: float, tau: float,
               p: PendubotParams) -> tuple[float, float, float, float, float]:
    """(d11, d12, d22, r1, r2): inertia terms and right-hand sides without stick-slip."""
    c2 = math.cos(q2)
    s2 = p.th3 * math.sin(q2)
    g12 = p.th5 * p.g0 * math.cos(q1 + q2)
    r1 = (tau + s2 * w2 * (2.0 * w1 + w2) - p.th4 * p.g0 * math.cos(q1) - g12
          - p.viscous[0] * w1)
    r2 = -s2 * w1 * w1 - g12 - p.viscous[1] * w2
    return p.th1 + p.th2 + 2.0 * p.th3 * c2, p.th2 + p.th3 * c2, p.th2, r1, r2


def _acc(q1: float, w1: float, q2: float, w2: float, tau: float, p: PendubotParams,
         f1: float, f2: float, lock1: bool, lock2: bool) -> tuple[float, float]:
    """Accelerations with friction torques f1, f2 [V] and stuck joints held still."""
    d11, d12, d22, r1, r2 = _residuals(q1, w1, q2, w2, tau, p)
    if lock1 and lock2:
        return 0.0, 0.0
    if lock1:
        return 0.0, (r2 - f2) / d22
    if lock2:
        return (r1 - f1) / d11, 0.0
    r1 -= f1
    r2 -= f2
    det = d11 * d22 - d12 * d12
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det


def holding_torques(x: State, tau: float, p: PendubotParams,
                    stuck: tuple[bool, bool]) -> tuple[float, float]:
    """Friction torque (2,) [V] each stuck joint needs to stay still (0 for a free joint).

    x: (q1, q1dot, q2, q2dot) with the stuck joints' velocities zero; the free joint moves
    under the model with its own Coulomb friction (sign of its velocity).
    """
    q1, w1, q2, w2 = x
    d11, d12, d22, r1, r2 = _residuals(q1, w1, q2, w2, tau, p)
    if stuck[0] and stuck[1]:
        return r1, r2
    if stuck[0]:
        a2 = (r2 - p.coulomb[1] * _sign(w2)) / d22
        return r1 - d12 * a2, 0.0
    if stuck[1]:
        a1 = (r1 - p.coulomb[0] * _sign(w1)) / d11
        return 0.0, r2 - d12 * a1
    return 0.0, 0.0


def _stick(q2: float, w1: float, w2: float, lock: list[bool],
           p: PendubotParams) -> tuple[float, float]:
    """Velocities after the joints in ``lock`` stick: an inelastic impulse at those joints
    only, so the free joint's generalised momentum is kept (kinetic energy never grows)."""
    if lock[0] and lock[1]:
        return 0.0, 0.0
    d12 = p.th2 + p.th3 * math.cos(q2)
    if lock[0]:
        return 0.0, w2 + d12 * w1 / p.th2
    return w1 + d12 * w2 / (p.th1 + p.th2 + 2.0 * p.th3 * math.cos(q2)), 0.0


def _sign(v: float) -> float:
    return 0.0 if v == 0.0 else math.copysign(1.0, v)


def stick_slip_substep(x: State, stuck: tuple[bool, bool], tau: float, h: float,
                       p: PendubotParams) -> tuple[State, tuple[bool, bool]]:
    """One RK4 sub-step of h [s] with tau [V] held; returns (new state, stuck flags)."""
    q1, w1, q2, w2 = x
    has = (p.coulomb[0] > 0.0 or p.static[0] > 0.0, p.coulomb[1] > 0.0 or p.static[1] > 0.0)
    lock = [has[0] and (stuck[0] or w1 == 0.0), has[1] and (stuck[1] or w2 == 0.0)]
    if lock[0]:
        w1 = 0.0
    if lock[1]:
        w2 = 0.0
    direction = [_sign(w1), _sign(w2)]
    if lock[0] or lock[1]:
        need = holding_torques((q1, w1, q2, w2), tau, p, (lock[0], lock[1]))
        for i in (0, 1):
            if lock[i] and abs(need[i]) > max(p.static[i], p.coulomb[i]):
                lock[i] = False
                direction[i] = _sign(need[i])
    f1 = p.coulomb[0] * direction[0]
    f2 = p.coulomb[1] * direction[1]
    l1, l2 = lock

    def acc(a: float, b: float, c: float, d: float) -> tuple[float, float]:
        return _acc(a, b, c, d, tau, p, f1, f2, l1, l2)

    a1, b1 = acc(q1, w1, q2, w2)
    w1b, w2b = w1 + 0.5 * h * a1, w2 + 0.5 * h * b1
    a2, b2 = acc(q1 + 0.5 * h * w1, w1b, q2 + 0.5 * h * w2, w2b)
    w1c, w2c = w1 + 0.5 * h * a2, w2 + 0.5 * h * b2
    a3, b3 = acc(q1 + 0.5 * h * w1b, w1c, q2 + 0.5 * h * w2b, w2c)
    w1d, w2d = w1 + h * a3, w2 + h * b3
    a4, b4 = acc(q1 + h * w1c, w1d, q2 + h * w2c, w2d)
    q1 += h / 6.0 * (w1 + 2.0 * w1b + 2.0 * w1c + w1d)
    q2 += h / 6.0 * (w2 + 2.0 * w2b + 2.0 * w2c + w2d)
    w1 += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    w2 += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    new_lock = list(lock)
    for i, w in ((0, w1), (1, w2)):
        if has[i] and not lock[i] and direction[i] != 0.0 and w * direction[i] <= 0.0:
            new_lock[i] = True  # the velocity reached zero within the sub-step
    if new_lock[0] or new_lock[1]:
        w1, w2 = _stick(q2, w1, w2, new_lock, p)
    return (q1, w1, q2, w2), (new_lock[0], new_lock[1])
