"""The key to the ``balance`` exercise: pole placement at the student's own target, on the
identified model.

u = u_e - K e [V], with K placing the thesis's linear poles on the linearisation of the
identified model (th1..th5, this law's parameters) at the target the lab gives the law
(``context.target``), and u_e the identified model's holding voltage there.
"""

from __future__ import annotations

from pendubot_controller.gains import LINEAR_POLES, linearised_at, place_linear
from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_model.model import NOMINAL, accelerations_of, upright_equilibrium
from pendubot_model.param_spec import ParamSpec
from pendubot_observer.high_gain_observer import DEFAULT_ALPHA, DEFAULT_EPSILON

#: The identified model's parameters th1..th5 [kg m^2, kg m] (defaults: the nominal ones).
MODEL_PARAMETERS = tuple(
    ParamSpec(name, getattr(NOMINAL, name), f'identified {name}', float_range=(1e-4, 10.0))
    for name in ('th1', 'th2', 'th3', 'th4', 'th5'))


class IdentifiedPolePlacement(BalanceLaw):
    """u = u_e - K e, placed on the identified model at context.target."""

    parameters = MODEL_PARAMETERS

    def __init__(self, context: LawContext, **th: float) -> None:
        super().__init__(context, **th)
        model = NOMINAL.with_changes(**th)
        q1_ref = context.target[0]
        A, B = linearised_at(q1_ref, model)
        self.K = [float(k) for k in place_linear(A, B, LINEAR_POLES)]
        self.u_e = float(upright_equilibrium(q1_ref, model).voltage)
        self.bias = observer_velocity_bias(context, self.u_e)

    def output(self, e: Error) -> float:
        K, (b1, b2) = self.K, self.bias
        return self.u_e - (K[0] * e[0] + K[1] * (e[1] - b1) + K[2] * e[2]
                           + K[3] * (e[3] - b2))


def observer_velocity_bias(context: LawContext, u_e: float) -> tuple[float, float]:
    """(q1dot, q2dot) [rad/s] the lab's observer reads for the arm at rest at the target
    held by u_e [V]: its model (the nominal one) accelerates the arm there by phi0, and at
    rest it reads alpha1 / alpha2 eps phi0 as velocity."""
    q1, q2 = context.target
    a1, a2 = accelerations_of(context.model)(q1, 0.0, q2, 0.0, u_e)
    scale = DEFAULT_ALPHA[0] / DEFAULT_ALPHA[1] * DEFAULT_EPSILON
    return scale * a1, scale * a2
