"""The lab's built-in balance laws (docs/design.md) and the conditional integrator (ch. 2).

Each is a `BalanceLaw` (pendubot_controller.law_api, docs/controllers.md), registered by
name in the entry-point group ``pendubot_controller.laws`` like any user's law, and its
class is named after that name (`NoneLaw`, `IntegralLaw`, `ConditionalLaw`). Each maps
the error ``e = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot)`` [rad, rad/s] to the law's output
``u_law`` [V] (the disturbance is added later, by the supervisor) and advances its own
state by one sample of dt [s]:

- ``none``:        u = -K e + u_e
- ``integral``:    u = -K_a [e, zeta] + u_e,   zeta' = e1                    state: zeta
- ``conditional``: u = -k phi((y + sigma) / mu),   sigma' = gamma (-sigma + mu phi(...)),
                   y = h . e; parameters mu and gamma                       state: sigma

Sample order: ``output(e)`` gives u_k from the state at t_k, ``advance(e, dt)`` then moves
the state to t_{k+1}; ``step(e, dt)`` does both (the per-sample path, the same bits). The
conditional integrator's sigma update is a convex combination of sigma and mu phi(.), so
|sigma| <= mu holds at every step (for gamma dt <= 1).

``match_output(u, e)`` sets a law's state so that its output equals u at error e (within
what the law can produce): used to switch laws or parameters without a jump.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_controller.law_registry import registered_names
from pendubot_model.param_spec import ParamSpec, ParamValue

#: The registered balance laws' names (the lab's three and any installed package's).
MODES = registered_names()


def _norm(z: np.ndarray) -> float:
    """Euclidean norm of z: (n,), summed in index order (the same bits on any machine)."""
    return math.sqrt(sum(float(c) * float(c) for c in z))


def unit_saturation(z: np.ndarray | float) -> np.ndarray | float:
    """phi(z) = z for |z| <= 1, z / |z| outside (the vector form of sat)."""
    if type(z) is float:  # the scalar integrator's case, without asking numpy
        return min(max(z, -1.0), 1.0)
    if np.ndim(z) == 0:
        return min(max(float(z), -1.0), 1.0)
    z = np.asarray(z, dtype=float)
    norm = _norm(z)
    return z / norm if norm > 1.0 else z


class ConditionalIntegrator:
    """The Singh-Khalil conditional integrator, for a scalar or vector output.

    mu: boundary-layer width (> 0); gamma: integrator rate (> 0); sigma0: initial state,
    clipped into |sigma| <= mu. The amplitude k is passed per call, since it may depend
    on the state (chapter 2's example uses k = 2|x2| + |x1| + 2.2). A scalar integrator
    keeps sigma as a float and computes with plain floats (the lab's per-sample path); a
    vector one keeps sigma as an array (n,).
    """

    def __init__(self, mu: float, gamma: float, sigma0: np.ndarray | float = 0.0) -> None:
        self.mu = check_mu(mu)
        if not (math.isfinite(gamma) and gamma > 0.0):
            raise ValueError(f'gamma must be positive, got {gamma!r}')
        self.gamma = float(gamma)
        self.sigma = self._clip(float(sigma0) if np.ndim(sigma0) == 0
                                else np.array(sigma0, dtype=float))

    def _clip(self, sigma: np.ndarray | float) -> np.ndarray | float:
        if isinstance(sigma, float):
            return min(max(sigma, -self.mu), self.mu)
        norm = _norm(sigma)
        return sigma * (self.mu / norm) if norm > self.mu else sigma

    def saturation(self, y: np.ndarray | float) -> np.ndarray | float:
        """phi((y + sigma) / mu)."""
        if isinstance(self.sigma, float):
            return unit_saturation((float(y) + self.sigma) / self.mu)
        return unit_saturation((np.asarray(y, dtype=float) + self.sigma) / self.mu)

    def output(self, y: np.ndarray | float, k: float) -> np.ndarray | float:
        """u = -k phi((y + sigma) / mu)."""
        return -k * self.saturation(y)

    def advance(self, y: np.ndarray | float, dt: float) -> None:
        """One explicit step of sigma' = gamma (-sigma + mu phi((y + sigma) / mu))."""
        a = min(self.gamma * dt, 1.0)
        self.sigma = (1.0 - a) * self.sigma + a * self.mu * self.saturation(y)

    def step(self, y: np.ndarray | float, k: float, dt: float) -> np.ndarray | float:
        """`output` (y, k), then `advance` (y, dt): u, with phi((y + sigma) / mu) formed
        once (both use the sigma before the step)."""
        phi = self.saturation(y)
        u = -k * phi
        a = min(self.gamma * dt, 1.0)
        self.sigma = (1.0 - a) * self.sigma + a * self.mu * phi
        return u

    def set_mu(self, mu: float) -> None:
        """Change mu keeping (y + sigma) / mu, and so the output, where |sigma| allows."""
        mu = check_mu(mu)
        sigma = self.sigma * (mu / self.mu)
        self.mu = mu
        self.sigma = self._clip(sigma)


def check_mu(mu: object) -> float:
    """mu as a float; refuses a non-finite or non-positive value."""
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not math.isfinite(mu) \
            or mu <= 0.0:
        raise ValueError(f'mu must be a positive finite number, got {mu!r}')
    return float(mu)


def dot4(gains: tuple[float, float, float, float], e: Error) -> float:
    """gains . e for (4,) vectors, summed in index order with plain floats.

    The laws' only vector arithmetic: a BLAS dot would round differently by CPU kernel.
    """
    return gains[0] * e[0] + gains[1] * e[1] + gains[2] * e[2] + gains[3] * e[3]


def _row4(values: np.ndarray) -> tuple[float, float, float, float]:
    """The (4,) gains ``values`` as plain floats, the operand of `dot4`."""
    g0, g1, g2, g3 = (float(v) for v in values)
    return g0, g1, g2, g3


class NoneLaw(BalanceLaw):
    """``none``: u = -K e + u_e, linear state feedback without an integrator."""

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        self.gains = gains = context.gains
        self._K = _row4(gains.K)
        self._u_e = float(gains.u_e)

    def output(self, e: Error) -> float:
        return self._u_e - dot4(self._K, e)

    def step(self, e: Error, dt: float) -> float:
        return self._u_e - dot4(self._K, e)


class IntegralLaw(BalanceLaw):
    """``integral``: u = -K_a [e, zeta] + u_e with zeta' = e1 (traditional integral
    action)."""

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        self.gains = gains = context.gains
        self._K_e = _row4(gains.K_a[:4])  # on e
        self._K_zeta = float(gains.K_a[4])
        self._u_e = float(gains.u_e)
        self.zeta = 0.0

    def output(self, e: Error) -> float:
        return self._u_e - dot4(self._K_e, e) - self._K_zeta * self.zeta

    def advance(self, e: Error, dt: float) -> None:
        self.zeta += dt * float(e[0])

    def step(self, e: Error, dt: float) -> float:
        u = self._u_e - dot4(self._K_e, e) - self._K_zeta * self.zeta
        self.zeta += dt * float(e[0])
        return u

    def match_output(self, u: float, e: Error) -> None:
        self.zeta = (self._u_e - dot4(self._K_e, e) - u) / self._K_zeta

    def state(self) -> dict[str, float]:
        return {'zeta': self.zeta}


class ConditionalLaw(BalanceLaw):
    """``conditional``: u = -k sat((y + sigma) / mu), y = h . e, the conditional integrator
    at the arm. Its parameters mu and gamma are declared here alone (the defaults are the
    thesis's); the lab always builds it with both."""

    parameters = (
        ParamSpec('mu', 0.25, 'conditional integrator boundary layer width',
                  float_range=(1e-4, 100.0)),
        ParamSpec('gamma', 1.0, "conditional integrator rate in sigma' = gamma (-sigma + "
                  'mu sat((y + sigma) / mu)) [1/s] (thesis: 1)', float_range=(1e-3, 1e3)),
    )

    def __init__(self, context: LawContext, mu: float, gamma: float) -> None:
        super().__init__(context, mu=mu, gamma=gamma)
        self.gains = gains = context.gains
        self._h = _row4(gains.h)
        self._k = float(gains.k)
        self.integrator = ConditionalIntegrator(mu, gamma)  # scalar: sigma, u are floats

    def output(self, e: Error) -> float:
        return cast(float, self.integrator.output(dot4(self._h, e), self._k))

    def advance(self, e: Error, dt: float) -> None:
        self.integrator.advance(dot4(self._h, e), dt)

    def step(self, e: Error, dt: float) -> float:
        return cast(float, self.integrator.step(dot4(self._h, e), self._k, dt))

    def match_output(self, u: float, e: Error) -> None:
        mu = self.integrator.mu
        z = min(max(-u / self._k, -1.0), 1.0)
        self.integrator.sigma = min(max(mu * z - dot4(self._h, e), -mu), mu)

    def set_parameters(self, **values: ParamValue) -> bool:
        """mu keeps (y + sigma) / mu, and so the output, where |sigma| allows; gamma
        changes the rate from the next sample. ValueError (nothing changed) on a bad value
        or name."""
        unknown = set(values) - {'mu', 'gamma'}
        if unknown:
            raise ValueError(f'the conditional law has no parameter(s) {sorted(unknown)}')
        gamma = values.get('gamma', self.integrator.gamma)
        if not isinstance(gamma, (int, float)):
            raise ValueError(f'gamma must be positive, got {gamma!r}')
        check = ConditionalIntegrator(check_mu(values.get('mu', self.integrator.mu)), gamma)
        if 'gamma' in values:
            self.integrator.gamma = check.gamma
        if 'mu' in values:
            self.integrator.set_mu(check.mu)
        self.params.update(values)
        return True

    def state(self) -> dict[str, float]:
        return {'sigma': cast(float, self.integrator.sigma)}
