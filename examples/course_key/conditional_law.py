"""The key to the ``conditional`` exercise: the conditional integrator of the thesis's
eqs. 2.8-2.9, written out, at the student's own target on the identified model.

    u = -k sat((y + sigma) / mu),   sigma' = gamma (-sigma + mu sat((y + sigma) / mu)),
    y = h . e_c,

e_c: the error e [rad, rad/s] with the lab observer's reading of a still arm taken off its
velocities (`observer_velocity_bias`); h, k: the lab's gains for the target when the
identified model is the nominal one (so the law is the lab's built-in one there), else h
designed from the identified model (y = 2 B^T P e, the thesis's recipe, `design_gains`);
k the parameter ``k`` when it is given (> 0), else the gains' (the thesis's 3 V). Away from
75 deg the arm needs more voltage to be held (u_e), and with the -1.6 V the law's bound k
must leave room beside it: make_key.py gives k and mu grown alike (k / mu, the gain inside
the boundary layer, stays the thesis's).
"""

from __future__ import annotations

from pendubot_controller.gains import design_gains
from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_model.model import NOMINAL, accelerations_of, upright_equilibrium
from pendubot_model.param_spec import ParamSpec
from pendubot_observer.high_gain_observer import DEFAULT_ALPHA, DEFAULT_EPSILON

TH = ('th1', 'th2', 'th3', 'th4', 'th5')


class OwnConditionalIntegrator(BalanceLaw):
    """Eqs. 2.8-2.9 with the thesis's explicit sample update of sigma."""

    parameters = (
        ParamSpec('mu', 0.25, 'boundary layer width', float_range=(1e-4, 100.0)),
        ParamSpec('gamma', 1.0, 'integrator rate [1/s]', float_range=(1e-3, 1e3)),
        ParamSpec('k', 0.0, "the bound of u [V] (0: the gains' k, the thesis's 3 V)",
                  float_range=(0.0, 10.0)),
        ParamSpec('q1_weight', 0.0, "added to h's entry on q1's error, relative to it",
                  float_range=(-1.0, 10.0)),
        *(ParamSpec(name, getattr(NOMINAL, name), f'identified {name}',
                    float_range=(1e-4, 10.0)) for name in TH),
    )

    def __init__(self, context: LawContext, mu: float, gamma: float, k: float,
                 q1_weight: float, **th: float) -> None:
        super().__init__(context, mu=mu, gamma=gamma, k=k, q1_weight=q1_weight, **th)
        model = NOMINAL.with_changes(**th)
        q1_ref, q2_ref = context.target
        if model == context.model:
            gains, self.bias = context.gains, (0.0, 0.0)
        else:
            gains = design_gains(q1_ref, model)
            u_e = upright_equilibrium(q1_ref, model).voltage
            a1, a2 = accelerations_of(context.model)(q1_ref, 0.0, q2_ref, 0.0, u_e)
            scale = DEFAULT_ALPHA[0] / DEFAULT_ALPHA[1] * DEFAULT_EPSILON
            self.bias = (scale * a1, scale * a2)
        self.h = [float(v) for v in gains.h]
        self.h[0] *= 1.0 + q1_weight
        self.k = float(k) if k > 0.0 else float(gains.k)
        self.mu, self.gamma, self.sigma = float(mu), float(gamma), 0.0

    def _phi(self, e: Error) -> float:
        h, (b1, b2) = self.h, self.bias
        y = h[0] * e[0] + h[1] * (e[1] - b1) + h[2] * e[2] + h[3] * (e[3] - b2)
        return min(max((y + self.sigma) / self.mu, -1.0), 1.0)

    def output(self, e: Error) -> float:
        return -self.k * self._phi(e)

    def advance(self, e: Error, dt: float) -> None:
        a = min(self.gamma * dt, 1.0)
        self.sigma = (1.0 - a) * self.sigma + a * self.mu * self._phi(e)

    def match_output(self, u: float, e: Error) -> None:
        h, (b1, b2) = self.h, self.bias
        y = h[0] * e[0] + h[1] * (e[1] - b1) + h[2] * e[2] + h[3] * (e[3] - b2)
        z = min(max(-u / self.k, -1.0), 1.0)
        self.sigma = min(max(self.mu * z - y, -self.mu), self.mu)

    def state(self) -> dict[str, float]:
        return {'sigma': self.sigma}
