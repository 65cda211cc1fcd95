"""A typical wrong answer to ``integral``: the linear law with an integral term added by
hand (the poles not placed again): with the thesis's -1.6 V the arm does not stay up."""

from __future__ import annotations

from pendubot_controller.law_api import BalanceLaw, Error, LawContext

#: [V/(rad s)] the hand-picked integral gain.
KI = 0.5


class WeakIntegralAction(BalanceLaw):
    """u = u_e - K e - KI zeta, zeta' = e1."""

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        self.K = [float(k) for k in context.gains.K]
        self.u_e = float(context.gains.u_e)
        self.zeta = 0.0

    def output(self, e: Error) -> float:
        K = self.K
        return (self.u_e - (K[0] * e[0] + K[1] * e[1] + K[2] * e[2] + K[3] * e[3])
                - KI * self.zeta)

    def advance(self, e: Error, dt: float) -> None:
        self.zeta += dt * e[0]

    def state(self) -> dict[str, float]:
        return {'zeta': self.zeta}
