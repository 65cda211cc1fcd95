"""A typical wrong answer to ``balance``: the poles placed well, but at the thesis's target
(75 deg) rather than one's own, so the holding voltage and the gains belong to another
point of the arm."""

from __future__ import annotations

import math

from pendubot_controller.gains import design_gains
from pendubot_controller.law_api import BalanceLaw, Error, LawContext


class ThesisTargetPolePlacement(BalanceLaw):
    """u = u_e(75 deg) - K(75 deg) e."""

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        gains = design_gains(math.radians(75.0), context.model)
        self.K = [float(k) for k in gains.K]
        self.u_e = float(gains.u_e)

    def output(self, e: Error) -> float:
        K = self.K
        return self.u_e - (K[0] * e[0] + K[1] * e[1] + K[2] * e[2] + K[3] * e[3])
