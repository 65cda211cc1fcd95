"""The key to the ``integral`` exercise: integral action at the student's own target, its
poles placed on the identified model.

u = u_e - K_a [e, zeta] [V], zeta' = e1 (q1's error [rad]), with K_a (5,) placing the
thesis's integral poles on the identified model (th1..th5, this law's parameters)
linearised at ``context.target``, augmented with zeta, and u_e its holding voltage there.
"""

from __future__ import annotations

from pendubot_controller.gains import INTEGRAL_POLES, linearised_at, place_integral
from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_model.model import NOMINAL, upright_equilibrium
from pendubot_model.param_spec import ParamSpec

TH = ('th1', 'th2', 'th3', 'th4', 'th5')


class IdentifiedIntegralAction(BalanceLaw):
    """u = u_e - K_a [e, zeta], zeta' = e1."""

    parameters = tuple(ParamSpec(name, getattr(NOMINAL, name), f'identified {name}',
                                 float_range=(1e-4, 10.0)) for name in TH)

    def __init__(self, context: LawContext, **th: float) -> None:
        super().__init__(context, **th)
        model = NOMINAL.with_changes(**th)
        q1_ref = context.target[0]
        A, B = linearised_at(q1_ref, model)
        self.K = [float(k) for k in place_integral(A, B, INTEGRAL_POLES)]
        self.u_e = float(upright_equilibrium(q1_ref, model).voltage)
        self.zeta = 0.0

    def _feedback(self, e: Error) -> float:
        K = self.K
        return K[0] * e[0] + K[1] * e[1] + K[2] * e[2] + K[3] * e[3]

    def output(self, e: Error) -> float:
        return self.u_e - self._feedback(e) - self.K[4] * self.zeta

    def advance(self, e: Error, dt: float) -> None:
        self.zeta += dt * e[0]

    def match_output(self, u: float, e: Error) -> None:
        self.zeta = (self.u_e - self._feedback(e) - u) / self.K[4]

    def state(self) -> dict[str, float]:
        return {'zeta': self.zeta}
