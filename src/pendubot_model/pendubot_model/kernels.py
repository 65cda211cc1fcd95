"""The frictionless arm's per-sample arithmetic as straight-line Python functions.

`pendubot_model.model.accelerations_of` and `pendubot_model.model.rk4_stepper` return these
for an arm without friction. Both are compiled once per (parameters, dt, sub-steps) from
one text of the accelerations (`_ACCELERATIONS`): the RK4 step has it written out at each
of its four stages, so a sample runs no Python call per stage (a call costs about as much
as the arithmetic it wraps: the step takes about 15 % less time than with one call per
stage).

The operations and their order are those of `pendubot_model.model.accelerations` and
`pendubot_model.model.rk4_step` (the reference functions): the same bits, which the model's
tests check for random states on several rigs. The constants are those the references
form first: th1 + th2, 2 th3, th4 g0, th5 g0, h / 2 and h / 6.
"""

from __future__ import annotations

from collections.abc import Callable
import math

#: The accelerations (a, b) [rad/s^2] at angles (q1, q2) [rad] and rates (w1, w2) [rad/s]
#: for the torque ``tau`` [V], as `pendubot_model.model.accelerations` forms them without
#: friction: r = [tau, 0] - C qdot - g, then D^-1 r by Cramer's rule.
_ACCELERATIONS = """\
c2 = cos({q2})
s2 = th3 * sin({q2})
d11 = th12 + th3x2 * c2
d12 = th2 + th3 * c2
g12 = g5 * cos({q1} + {q2})
r1 = tau - -s2 * {w2} * (2.0 * {w1} + {w2}) - g4 * cos({q1}) - g12
r2 = -(s2 * {w1} * {w1}) - g12
det = d11 * th2 - d12 * d12
{a} = (th2 * r1 - d12 * r2) / det
{b} = (d11 * r2 - d12 * r1) / det"""


def _accelerations(q1: str, w1: str, q2: str, w2: str, a: str, b: str, indent: str) -> str:
    text = _ACCELERATIONS.format(q1=q1, w1=w1, q2=q2, w2=w2, a=a, b=b)
    return '\n'.join(indent + line for line in text.splitlines())


_ACC_SOURCE = f"""\
def acc(q1, w1, q2, w2, tau):
{_accelerations('q1', 'w1', 'q2', 'w2', 'a', 'b', '    ')}
    return a, b
"""

# One RK4 sub-step per pass: stage k's state is (x1, wk1, x2, wk2), its accelerations
# (ak, bk); as `rk4_step`, the stages' rates are w + h/2 a1, w + h/2 a2 and w + h a3.
_STEP_SOURCE = f"""\
def step(q1, w1, q2, w2, tau):
    for _ in steps:
{_accelerations('q1', 'w1', 'q2', 'w2', 'a1', 'b1', '        ')}
        w1b = w1 + hh * a1
        w2b = w2 + hh * b1
        x1 = q1 + hh * w1
        x2 = q2 + hh * w2
{_accelerations('x1', 'w1b', 'x2', 'w2b', 'a2', 'b2', '        ')}
        w1c = w1 + hh * a2
        w2c = w2 + hh * b2
        x1 = q1 + hh * w1b
        x2 = q2 + hh * w2b
{_accelerations('x1', 'w1c', 'x2', 'w2c', 'a3', 'b3', '        ')}
        w1d = w1 + h * a3
        w2d = w2 + h * b3
        x1 = q1 + h * w1c
        x2 = q2 + h * w2c
{_accelerations('x1', 'w1d', 'x2', 'w2d', 'a4', 'b4', '        ')}
        q1 += h6 * (w1 + 2.0 * w1b + 2.0 * w1c + w1d)
        q2 += h6 * (w2 + 2.0 * w2b + 2.0 * w2c + w2d)
        w1 += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        w2 += h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return q1, w1, q2, w2
"""
_ACC_CODE = compile(_ACC_SOURCE, '<pendubot_model.kernels acc>', 'exec')
_STEP_CODE = compile(_STEP_SOURCE, '<pendubot_model.kernels step>', 'exec')


def _arm_constants(th: tuple[float, float, float, float, float], g0: float) -> dict:
    th1, th2, th3, th4, th5 = th
    return {'cos': math.cos, 'sin': math.sin, 'th12': th1 + th2, 'th3x2': 2.0 * th3,
            'th2': th2, 'th3': th3, 'g4': th4 * g0, 'g5': th5 * g0}


def frictionless_accelerations(th: tuple[float, float, float, float, float], g0: float
                               ) -> Callable[[float, float, float, float, float],
                                             tuple[float, float]]:
    """f(q1, q1dot, q2, q2dot, tau) -> (q1ddot, q2ddot) [rad/s^2] of the arm with
    parameters th = (th1..th5) and g0 as `PendubotParams` has them, for angles [rad], rates
    [rad/s] and
    torque [V]."""
    namespace = _arm_constants(th, g0)
    exec(_ACC_CODE, namespace)  # noqa: S102 - the module's own text, see its docstring
    return namespace['acc']


def frictionless_rk4(th: tuple[float, float, float, float, float], g0: float, dt: float,
                     substeps: int) -> Callable[[float, float, float, float, float],
                                                tuple[float, float, float, float]]:
    """f(q1, q1dot, q2, q2dot, tau) -> the state (q1, q1dot, q2, q2dot) [rad, rad/s] after
    dt [s] of classical RK4 in ``substeps`` equal sub-steps with tau [V] held."""
    h = dt / substeps
    namespace = _arm_constants(th, g0) | {'h': h, 'hh': 0.5 * h, 'h6': h / 6.0,
                                          'steps': range(substeps)}
    exec(_STEP_CODE, namespace)  # noqa: S102 - the module's own text, see its docstring
    return namespace['step']
