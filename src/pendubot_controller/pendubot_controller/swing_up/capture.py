"""The energy swing-up's catch: whether the capture law can hold the arm, and the law.

Near upright, with link 1 feedback-linearised (q1'' = v), link 2's tilt from upright
phi = q1 + q2 - pi/2 obeys phi'' = a sin(phi) - b (cos(q2) v + sin(q2) q1dot^2) with
a = th5 g0 / th2 [1/s^2] and b = th3 / th2 (`PflCapture`). Linearised, link 2 alone
(v = 0) has the modes phid -+ lam phi, lam = sqrt(a): the stable one decays by itself (link
2 arriving at upright), the unstable one

    m = phid + lam phi      [rad/s],   m' = lam m - b cos(q2) v

is what the capture law has to remove, with link 1: the link-1 speed it costs grows with
|m|. Which sign of m is harder depends on q2: removing m < 0 (left alone, link 2 would
fall to phi < 0) with q2 > 0 takes v < 0, which moves link 1 so that |q2| grows and link 2's
coupling b cos(q2) shrinks, while the centrifugal term -b sin(q2) q1dot^2 pushes m further
negative; with q2 < 0 it is m > 0 that is hard. So the catch asks for m inside an interval
that is narrower on the adverse side (m sign(q2) < 0) than on the other.

`PflCapture` is the catch law on the linearised arm. States x: (4,) [q1, q1dot, q2, q2dot]
in rad, rad/s. Plain floats.
"""

from __future__ import annotations

import math

from pendubot_controller.swing_up.shared import LinkOneDisturbance
from pendubot_model.model import (
    NOMINAL,
    PendubotParams,
    link2_pendulum,
    link2_tilt,
    upright_error,
    wrap_angle,
)
from pendubot_model.portable_linalg import place_single_input

#: Largest link-2 tilt from upright [rad] at which the energy swing-up catches.
CATCH_TILT = 0.5
#: The adverse side's bound on the unstable mode, as a fraction of the other side's.
ADVERSE_FRACTION = 1.0 / 3.0


def unstable_mode(x: tuple[float, float, float, float] | list[float], a: float) -> float:
    """m = (q1dot + q2dot) + sqrt(a) phi [rad/s] of x: (4,) [rad, rad/s], phi the tilt of
    link 2 from upright (wrapped), a = th5 g0 / th2 [1/s^2] (> 0)."""
    return x[1] + x[3] + math.sqrt(a) * link2_tilt(x[0], x[2])


def in_capture_basin(x: tuple[float, float, float, float] | list[float], q1_ref: float,
                     a: float, rate: float, window: float, rate_link1: float,
                     tilt: float = CATCH_TILT) -> bool:
    """True if the state x: (4,) [rad, rad/s] may be caught at the target q1_ref [rad]:
    |q1 - q1_ref| < window [rad], |q1dot| < rate_link1 [rad/s], the tilt |phi| < tilt
    [rad], and the unstable mode m (sign flipped for q2 < 0) inside
    (-ADVERSE_FRACTION rate, rate) [rad/s]; a = th5 g0 / th2 [1/s^2]."""
    if not (abs(wrap_angle(x[0] - q1_ref)) < window and abs(x[1]) < rate_link1
            and upright_error(x[0], x[2]) < tilt):
        return False
    m = unstable_mode(x, a)
    if math.sin(x[2]) < 0.0:
        m = -m
    return -ADVERSE_FRACTION * rate < m < rate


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
