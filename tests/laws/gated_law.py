"""A balance law whose new parameters take as long as the test says (test input).

`GatedLaw`: linear feedback, u = u_e - gain K e, with a parameter ``gain``; taking a new
gain live (`set_parameters`) waits until its ``gate`` is open, as a long design would. It
refuses a gain of 3 (as a design that fails would).
"""

from __future__ import annotations

import threading

from pendubot_controller.law_api import BalanceLaw, LawContext
from pendubot_model.param_spec import ParamSpec


class GatedLaw(BalanceLaw):
    """u = u_e - gain K e (no state)."""

    parameters = (ParamSpec('gain', 1.0, 'factor on the linear gains', float_range=(0.5, 4.0)),)
    #: Open: new parameters are taken at once; closed: `set_parameters` waits for it.
    gate = threading.Event()

    def __init__(self, context: LawContext, gain: float = 1.0) -> None:
        super().__init__(context, gain=gain)
        self.K = tuple(float(v) for v in context.gains.K)
        self.gain = gain

    def output(self, e) -> float:
        K = self.K
        return self.context.u_e - self.gain * (K[0] * e[0] + K[1] * e[1] + K[2] * e[2]
                                               + K[3] * e[3])

    def set_parameters(self, **values: float) -> bool:
        if not self.gate.wait(timeout=60.0):
            raise RuntimeError('the gate was never opened')
        if values.get('gain') == 3.0:
            raise ValueError('no design for a gain of 3')
        self.gain = values.get('gain', self.gain)
        self.params = {**self.params, **values}
        return True
