"""Whether the capture law can hold the arm: the catch test of the energy swing-up.

Near upright, with link 1 feedback-linearised (q1'' = v), link 2's tilt from upright
phi = q1 + q2 - pi/2 obeys phi'' = a sin(phi) - b (cos(q2) v + sin(q2) q1dot^2) with
a = th5 g0 / th2 [1/s^2] and b = th3 / th2 (swing_up.PflCapture). Linearised, link 2 alone
(v = 0) has the modes phid -+ lam phi, lam = sqrt(a): the stable one decays by itself (link
2 arriving at upright), the unstable one

    m = phid + lam phi      [rad/s],   m' = lam m - b cos(q2) v

is what the capture law has to remove, with link 1: the link-1 speed it costs grows with
|m|. Which sign of m is harder depends on q2: removing m < 0 (left alone, link 2 would
fall to phi < 0) with q2 > 0 takes v < 0, which moves link 1 so that |q2| grows and link 2's
coupling b cos(q2) shrinks, while the centrifugal term -b sin(q2) q1dot^2 pushes m further
negative; with q2 < 0 it is m > 0 that is hard. So the catch asks for m inside an interval
that is narrower on the adverse side (m sign(q2) < 0) than on the other. Plain floats.
"""

from __future__ import annotations

import math

from pendubot_model.model import link2_tilt, upright_error, wrap_angle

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
