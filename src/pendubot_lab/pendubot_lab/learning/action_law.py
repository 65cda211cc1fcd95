"""The environment's action as what the lab runs: a balance law, or a whole controller.

Both output the voltage [V] the environment last set (`action`); the lab does the rest as
for any law (the disturbance after it, the amplifier's saturation, fall detection).
"""

from __future__ import annotations

import numpy as np

from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_model.param_spec import ParamValue

#: The spec of `ActionLaw` for `SupervisorSettings.integrator_mode`.
ACTION_LAW = f'{__name__}:ActionLaw'
#: The spec of `ActionController` for `LoopConfig.controller`.
ACTION_CONTROLLER = f'{__name__}:ActionController'


class ActionLaw(BalanceLaw):
    """u_law = `action` [V]; until the first action, the holding voltage u_e (the sample of
    the catch)."""

    def __init__(self, context: LawContext, **params: ParamValue) -> None:
        super().__init__(context, **params)
        self.action = context.u_e

    def output(self, e: Error) -> float:
        return self.action


class ActionController:
    """A whole controller of one's own (`pendubot_controller.own_controller`): the command
    is `action` [V] (0 V until the first action)."""

    def __init__(self) -> None:
        self.action = 0.0

    def update(self, t: float, xhat: np.ndarray) -> float:
        return self.action
