"""LQR with integral action on the q1 error: a balance law in a package of its own.

The lab's linearisation at the target (`pendubot_controller.gains.linearised_at`, the
context's nominal model), A: (4, 4), B: (4, 1), is augmented with the integral of the q1
error, z' = e1, to the state [e, z] = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot, z) [rad,
rad/s, rad s]:

    A_a = [[A, 0], [1 0 0 0, 0]],   b_a = [B; 0]          (5, 5) and (5,)

and the law minimises the integral of ([e, z]^T Q [e, z] + r u^2) dt with

    Q = diag(q_angle, q_rate, q_angle, q_rate, q_integral),

its parameters (ROS parameters law.q_angle, ... of the controller node). The gains K_a:
(5,) come from the Riccati equation by Kleinman's Newton iteration (`lqr_design`),
started from the lab's pole-placement gains for the same augmented system
(`pendubot_controller.gains.place_integral`, stabilising by construction), in portable
arithmetic: the same bits on every machine. Per sample, in plain floats:

    u = u_e - K_a[:4] . e - K_a[4] z,        z <- z + dt e1

(u_e: the holding voltage of the run's gains; the integral absorbs any error in it and
the constant disturbance, so q1 ends at its target). Its state is z [rad s].
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
import math

from pendubot_controller.gains import linearised_at, place_integral
from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_controller.laws import dot4
from pendubot_model.model import PendubotParams
from pendubot_model.param_spec import ParamSpec
from pendubot_model.portable_linalg import to_matrix

from .lqr_design import LqrDesign, solve_lqr

#: The law's parameters in the order of `lqr_integral_design`'s weights.
WEIGHTS = ('q_angle', 'q_rate', 'q_integral', 'r')


def augmented_system(q1_ref: float, model: PendubotParams
                     ) -> tuple[list[list[float]], list[float]]:
    """(A_a: (5, 5), b_a: (5,)): the linearisation at the upright target with link 1 at
    q1_ref [rad], augmented with z' = e1."""
    return _augmented(*linearised_at(q1_ref, model))


def _augmented(A: Sequence[Sequence[float]], B: Sequence[Sequence[float]]
               ) -> tuple[list[list[float]], list[float]]:
    """A: (4, 4), B: (4, 1) -> (A_a: (5, 5), b_a: (5,))."""
    a = [row + [0.0] for row in to_matrix(A)] + [[1.0, 0.0, 0.0, 0.0, 0.0]]
    return a, [float(row[0]) for row in B] + [0.0]


def weight_matrix(q_angle: float, q_rate: float, q_integral: float) -> list[list[float]]:
    """Q = diag(q_angle, q_rate, q_angle, q_rate, q_integral): (5, 5)."""
    diagonal = (q_angle, q_rate, q_angle, q_rate, q_integral)
    return [[diagonal[i] if i == j else 0.0 for j in range(5)] for i in range(5)]


@lru_cache(maxsize=32)
def lqr_integral_design(q1_ref: float, model: PendubotParams, q_angle: float, q_rate: float,
                        q_integral: float, r: float) -> LqrDesign:
    """The LQR design on [e, z] for the target q1_ref [rad] and the weights (cached: the
    lab builds the law anew at every catch, and that sample must not wait for a design).

    ValueError if the Riccati iteration fails (see `lqr_design.solve_lqr`).
    """
    A, B = linearised_at(q1_ref, model)
    a, b = _augmented(A, B)
    start = [float(v) for v in place_integral(A, B)]
    return solve_lqr(a, b, weight_matrix(q_angle, q_rate, q_integral), r, start)


class LqrIntegralLaw(BalanceLaw):
    """u = u_e - K_a [e, z], z' = e1, K_a the LQR gains for the weights (module docstring)."""

    parameters = (
        ParamSpec('q_angle', 1.0, 'LQR weight on the angle errors q1 - q1_ref and '
                  'q2 - q2_ref [V^2/rad^2]', float_range=(1e-3, 1e3)),
        ParamSpec('q_rate', 0.0, 'LQR weight on the joint rates [V^2 s^2/rad^2]',
                  float_range=(0.0, 1e2)),
        ParamSpec('q_integral', 100.0, 'LQR weight on z, the integral of the q1 error '
                  '[V^2/(rad^2 s^2)]', float_range=(1e-3, 1e4)),
        ParamSpec('r', 1.0, 'LQR weight on the voltage (larger: gentler gains)',
                  float_range=(1e-2, 1e2)),
    )

    def __init__(self, context: LawContext, **weights: float) -> None:
        """weights: q_angle, q_rate, q_integral, r (each defaults to its declaration's)."""
        super().__init__(context, **{p.name: weights.pop(p.name, p.default)
                                     for p in self.parameters})
        if weights:
            raise TypeError(f'the LQR integral law has no parameter(s) {sorted(weights)}')
        self._u_e = float(context.u_e)
        self.z = 0.0
        self._design(self.params)

    def _design(self, weights: dict[str, float]) -> None:
        """Design for ``weights`` (every one of WEIGHTS) and take the gains; ValueError
        (nothing changed) for a value out of its declared range or a failed design."""
        declared = {p.name: p for p in self.parameters}
        for name in WEIGHTS:
            declared[name].check(weights[name])
        design = lqr_integral_design(self.context.target[0], self.context.model,
                                     *(float(weights[name]) for name in WEIGHTS))
        self.design = design
        self.K_a = design.K
        self._k_z = design.K[4]

    def output(self, e: Error) -> float:
        return self._u_e - dot4(self.K_a, e) - self._k_z * self.z

    def advance(self, e: Error, dt: float) -> None:
        self.z += dt * float(e[0])

    def step(self, e: Error, dt: float) -> float:
        u = self._u_e - dot4(self.K_a, e) - self._k_z * self.z
        self.z += dt * float(e[0])
        return u

    def match_output(self, u: float, e: Error) -> None:
        """z such that output(e) == u: the switch into this law keeps the voltage."""
        if math.isfinite(u):
            self.z = (self._u_e - dot4(self.K_a, e) - u) / self._k_z

    def set_parameters(self, **values: float) -> bool:
        """New weights live: the gains are designed again and z kept (the lab then matches
        z to the last output, so the voltage does not jump). ValueError on an unknown name
        or a value out of range, changing nothing."""
        unknown = sorted(set(values) - set(WEIGHTS))
        if unknown:
            raise ValueError(f'the LQR integral law has no parameter(s) {unknown}')
        weights = {**self.params, **values}
        self._design(weights)
        self.params = weights
        return True

    def state(self) -> dict[str, float]:
        return {'z': self.z}
