"""Balance laws of a user's own, one file, as docs/controllers.md shows them (test input).

- `EtaLaw`: the thesis integral law written anew, with its integral state named eta and a
  parameter scaling the integral gain (scale = 1 gives the integral law's numbers).
- `CountingLaw`: linear feedback that counts its calls (its state ``calls``).
- `FailingLaw`: linear feedback that fails at its ``fail_at``-th call, as ``how`` says.
- `BrokenLaw`: raises while it is built.
"""

from __future__ import annotations

import math

from pendubot_controller.law_api import BalanceLaw, LawContext
from pendubot_model.param_spec import ParamSpec


class EtaLaw(BalanceLaw):
    """u = u_e - K_a[:4] e - scale K_a[4] eta, eta' = e1."""

    parameters = (ParamSpec('scale', 1.0, 'factor on the integral gain',
                            float_range=(0.0, 5.0)),)

    def __init__(self, context: LawContext, scale: float = 1.0) -> None:
        super().__init__(context, scale=scale)
        self.k = tuple(float(v) for v in context.gains.K_a)
        self.scale = scale
        self.eta = 0.0

    def _linear(self, e) -> float:
        k = self.k
        return k[0] * e[0] + k[1] * e[1] + k[2] * e[2] + k[3] * e[3]

    def output(self, e) -> float:
        return self.context.u_e - self._linear(e) - (self.scale * self.k[4]) * self.eta

    def advance(self, e, dt: float) -> None:
        self.eta += dt * float(e[0])

    def match_output(self, u: float, e) -> None:
        self.eta = (self.context.u_e - self._linear(e) - u) / (self.scale * self.k[4])

    def state(self) -> dict[str, float]:
        return {'eta': self.eta}


class CountingLaw(BalanceLaw):
    """u = u_e - K e; state: how many times output was called on this instance."""

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        self.K = tuple(float(v) for v in context.gains.K)
        self.calls = 0

    def output(self, e) -> float:
        self.calls += 1
        K = self.K
        return self.context.u_e - (K[0] * e[0] + K[1] * e[1] + K[2] * e[2] + K[3] * e[3])

    def state(self) -> dict[str, float]:
        return {'calls': float(self.calls)}


class FailingLaw(CountingLaw):
    """CountingLaw that fails at its fail_at-th call: raises, returns nan, inf or text."""

    parameters = (ParamSpec('fail_at', 100, 'the call that fails', int_range=(1, 10**9)),
                  ParamSpec('how', 'raise', 'how it fails',
                            choices=('raise', 'nan', 'inf', 'text')))

    def __init__(self, context: LawContext, fail_at: int = 100, how: str = 'raise') -> None:
        super().__init__(context)
        self.fail_at, self.how = fail_at, how

    def output(self, e):
        u = super().output(e)
        if self.calls != self.fail_at:
            return u
        if self.how == 'raise':
            raise RuntimeError('the law gave up')
        return {'nan': math.nan, 'inf': math.inf, 'text': 'one volt'}[self.how]


class BrokenLaw(BalanceLaw):
    def __init__(self, context: LawContext) -> None:
        raise RuntimeError('no gains for me')
