"""Balance laws (spec section 4) and the generic conditional integrator (chapter 2).

Each balance law maps the error ``e = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot)`` [rad,
rad/s] to the law's output ``u_law`` [V] (the disturbance is added later, by the
supervisor) and advances its own state by one sample of dt [s]:

- ``none``:        u = -K e + u_e
- ``integral``:    u = -K_a [e, zeta] + u_e,   zeta' = e1
- ``conditional``: u = -k phi((y + sigma) / mu),   sigma' = gamma (-sigma + mu phi(...)),
                   y = h . e

Sample order: ``output(e)`` gives u_k from the state at t_k, ``advance(e, dt)`` then moves
the state to t_{k+1}. The conditional integrator's sigma update is a convex combination
of sigma and mu phi(.), so |sigma| <= mu holds at every step (for gamma dt <= 1).

``match_output(u, e)`` sets a law's state so that its output equals u at error e (within
what the law can produce): used to switch modes or parameters without a jump.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from pendubot_controller.gains import BalanceGains

MODES = ('none', 'integral', 'conditional')


def unit_saturation(z: np.ndarray | float) -> np.ndarray | float:
    """phi(z) = z for |z| <= 1, z / |z| outside (the vector form of sat)."""
    if np.ndim(z) == 0:
        return min(max(float(z), -1.0), 1.0)
    z = np.asarray(z, dtype=float)
    norm = float(np.linalg.norm(z))
    return z / norm if norm > 1.0 else z


class ConditionalIntegrator:
    """The Singh-Khalil conditional integrator, for a scalar or vector output.

    mu: boundary-layer width (> 0); gamma: integrator rate (> 0); sigma0: initial state,
    clipped into |sigma| <= mu. The amplitude k is passed per call, since it may depend
    on the state (chapter 2's example uses k = 2|x2| + |x1| + 2.2).
    """

    def __init__(self, mu: float, gamma: float = 1.0, sigma0: np.ndarray | float = 0.0) -> None:
        self.mu = check_mu(mu)
        if not (math.isfinite(gamma) and gamma > 0.0):
            raise ValueError(f'gamma must be positive, got {gamma!r}')
        self.gamma = float(gamma)
        self.sigma = self._clip(np.asarray(sigma0, dtype=float).copy())

    def _clip(self, sigma: np.ndarray) -> np.ndarray:
        norm = float(np.linalg.norm(sigma))
        return sigma * (self.mu / norm) if norm > self.mu else sigma

    def saturation(self, y: np.ndarray | float) -> np.ndarray | float:
        """phi((y + sigma) / mu)."""
        return unit_saturation((np.asarray(y, dtype=float) + self.sigma) / self.mu)

    def output(self, y: np.ndarray | float, k: float) -> np.ndarray | float:
        """u = -k phi((y + sigma) / mu)."""
        return -k * self.saturation(y)

    def advance(self, y: np.ndarray | float, dt: float) -> None:
        """One explicit step of sigma' = gamma (-sigma + mu phi((y + sigma) / mu))."""
        a = min(self.gamma * dt, 1.0)
        self.sigma = (1.0 - a) * self.sigma + a * self.mu * np.asarray(self.saturation(y))

    def set_mu(self, mu: float) -> None:
        """Change mu keeping (y + sigma) / mu, and so the output, where |sigma| allows."""
        mu = check_mu(mu)
        self.sigma = self._clip(self.sigma * (mu / self.mu))
        self.mu = mu


def check_mu(mu: float) -> float:
    """mu as a float; refuses a non-finite or non-positive value."""
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not math.isfinite(mu) \
            or mu <= 0.0:
        raise ValueError(f'mu must be a positive finite number, got {mu!r}')
    return float(mu)


class BalanceLaw(Protocol):
    """What the supervisor needs from a balance law."""

    mode: str

    def output(self, e: np.ndarray) -> float: ...

    def advance(self, e: np.ndarray, dt: float) -> None: ...

    def match_output(self, u: float, e: np.ndarray) -> None: ...

    def integrator_state(self) -> tuple[float, float]:
        """(sigma, zeta), nan where the law has no such state."""
        ...


class LinearLaw:
    """u = -K e + u_e: linear state feedback, no integrator."""

    mode = 'none'

    def __init__(self, gains: BalanceGains) -> None:
        self.gains = gains

    def output(self, e: np.ndarray) -> float:
        return float(self.gains.u_e - self.gains.K @ e)

    def advance(self, e: np.ndarray, dt: float) -> None:
        pass

    def match_output(self, u: float, e: np.ndarray) -> None:
        pass

    def integrator_state(self) -> tuple[float, float]:
        return math.nan, math.nan


class IntegralLaw:
    """u = -K_a [e, zeta] + u_e with zeta' = e1 (traditional integral action)."""

    mode = 'integral'

    def __init__(self, gains: BalanceGains) -> None:
        self.gains = gains
        self.zeta = 0.0

    def output(self, e: np.ndarray) -> float:
        K_a = self.gains.K_a
        return float(self.gains.u_e - K_a[:4] @ e - K_a[4] * self.zeta)

    def advance(self, e: np.ndarray, dt: float) -> None:
        self.zeta += dt * float(e[0])

    def match_output(self, u: float, e: np.ndarray) -> None:
        K_a = self.gains.K_a
        self.zeta = float((self.gains.u_e - K_a[:4] @ e - u) / K_a[4])

    def integrator_state(self) -> tuple[float, float]:
        return math.nan, self.zeta


class ConditionalLaw:
    """u = -k sat((y + sigma) / mu), y = h . e: the conditional integrator at the arm."""

    mode = 'conditional'

    def __init__(self, gains: BalanceGains, mu: float) -> None:
        self.gains = gains
        self.integrator = ConditionalIntegrator(mu)

    def _y(self, e: np.ndarray) -> float:
        return float(self.gains.h @ e)

    def output(self, e: np.ndarray) -> float:
        return float(self.integrator.output(self._y(e), self.gains.k))

    def advance(self, e: np.ndarray, dt: float) -> None:
        self.integrator.advance(self._y(e), dt)

    def match_output(self, u: float, e: np.ndarray) -> None:
        mu = self.integrator.mu
        z = min(max(-u / self.gains.k, -1.0), 1.0)
        sigma = min(max(mu * z - self._y(e), -mu), mu)
        self.integrator.sigma = np.asarray(sigma)

    def set_mu(self, mu: float) -> None:
        self.integrator.set_mu(mu)

    def integrator_state(self) -> tuple[float, float]:
        return float(self.integrator.sigma), math.nan


def make_law(mode: str, gains: BalanceGains, mu: float) -> BalanceLaw:
    """The balance law for ``mode`` ('none', 'integral' or 'conditional')."""
    if mode == 'none':
        return LinearLaw(gains)
    if mode == 'integral':
        return IntegralLaw(gains)
    if mode == 'conditional':
        return ConditionalLaw(gains, mu)
    raise ValueError(f'unknown integrator mode {mode!r}; expected one of {MODES}')
