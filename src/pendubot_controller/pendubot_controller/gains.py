"""Balance-controller gains: the thesis's (Appendix A) verbatim, or designed from the model.

All gains act on the error ``e = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot)`` [rad, rad/s]
about an upright equilibrium, with the convention ``u = -K e + u_e`` [V]. The thesis
writes ``u = G e`` with ``G = -K``.

Design from the model, for any target on the equilibrium manifold q1 + q2 = pi/2:
- linear: pole placement on the linearisation with the thesis's poles;
- integral: the same on the system augmented with ``zeta' = e1``, thesis poles;
- conditional: output ``y = 2 B^T P e`` with ``(A - BK)^T P + P (A - BK) = -q I``.

The design runs in `pendubot_model.portable_linalg` (Ackermann's formula, the Lyapunov
equation's Kronecker form), not LAPACK, so the gains have the same bits on any machine.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import math

import numpy as np

from pendubot_model.model import (
    NOMINAL,
    THESIS_TARGET_Q1,
    PendubotParams,
    linearise,
    upright_equilibrium,
)
from pendubot_model.portable_linalg import (
    add,
    identity,
    matvec,
    place_single_input,
    scaled,
    solve_lyapunov,
    to_matrix,
    transpose,
)

LINEAR_POLES = (-10.15 + 7.66j, -10.15 - 7.66j, -8.3, -4.2)
INTEGRAL_POLES = (-23.67, -6.76 + 5.1844j, -6.76 - 5.1844j, -7.1618, -4.88)
LYAPUNOV_Q = 0.0206
CONDITIONAL_K = 3.0

# Appendix A, as printed (u = G e): linear, integral (last entry on zeta), conditional y.
THESIS_LINEAR_K = -np.array([16.4615, 3.1287, 16.242, 2.0658])
THESIS_INTEGRAL_K = -np.array([51.5023, 8.6022, 40.0770, 5.1840, 23.3882])
THESIS_CONDITIONAL_H = 3.5 * np.array([-0.811, -0.145, -0.8045, -0.1])
THESIS_HOLDING_VOLTAGE = 0.5296

GAIN_SOURCES = ('thesis', 'model')


@dataclass(frozen=True)
class BalanceGains:
    """Everything the balance laws need about one target.

    q_ref: (2,) target angles [rad]; u_e: holding voltage [V]; K: (4,) linear gains;
    K_a: (5,) integral gains on [e, zeta]; h: (4,) conditional output y = h . e;
    k: conditional amplitude [V]; source: 'thesis' or 'model'.
    """

    q_ref: tuple[float, float]
    u_e: float
    K: np.ndarray
    K_a: np.ndarray
    h: np.ndarray
    k: float
    source: str


def linearised_at(q1_ref: float, params: PendubotParams = NOMINAL
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(A: (4, 4), B: (4, 1)) at the upright equilibrium with link 1 at q1_ref [rad]."""
    eq = upright_equilibrium(q1_ref, params)
    A, B = linearise(eq.x, eq.voltage, params)
    return A, B.reshape(4, 1)


def _check_controllable(A: np.ndarray, B: np.ndarray, q1_ref: float) -> None:
    ctrb = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(A.shape[0])])
    s = np.linalg.svd(ctrb, compute_uv=False)
    if s[-1] / s[0] < 1e-6:
        raise ValueError(
            f'the linearisation at q1 = {math.degrees(q1_ref):.1f} deg is not controllable;'
            ' choose another point of the equilibrium manifold')


def place_linear(A: np.ndarray, B: np.ndarray,
                 poles: tuple[complex, ...] = LINEAR_POLES) -> np.ndarray:
    """K: (4,) placing the eigenvalues of A - B K at ``poles``."""
    return np.array(place_single_input(to_matrix(A.tolist()), B.ravel().tolist(), poles))


def place_integral(A: np.ndarray, B: np.ndarray,
                   poles: tuple[complex, ...] = INTEGRAL_POLES) -> np.ndarray:
    """K_a: (5,) for the system augmented with zeta' = e1 (q1 error integral)."""
    Aa = [row + [0.0] for row in to_matrix(A.tolist())] + [[1.0, 0.0, 0.0, 0.0, 0.0]]
    return np.array(place_single_input(Aa, B.ravel().tolist() + [0.0], poles))


def conditional_output(A: np.ndarray, B: np.ndarray, K: np.ndarray,
                       q: float = LYAPUNOV_Q) -> np.ndarray:
    """h = 2 B^T P: (4,), with (A - B K)^T P + P (A - B K) = -q I."""
    b = B.ravel().tolist()
    Acl = add(to_matrix(A.tolist()), [[bi * k for k in K.tolist()] for bi in b], -1.0)
    P = solve_lyapunov(Acl, scaled(identity(4), q))
    return np.array([2.0 * v for v in matvec(transpose(P), b)])


@lru_cache(maxsize=64)
def design_gains(q1_ref: float = THESIS_TARGET_Q1, params: PendubotParams = NOMINAL,
                 k: float = CONDITIONAL_K) -> BalanceGains:
    """Gains designed from the model for the upright target with link 1 at q1_ref [rad].

    Cached per (q1_ref, params, k): a parameter change is validated by building the
    controller's supervisor, and the design takes milliseconds. The arrays are read-only.
    """
    A, B = linearised_at(q1_ref, params)
    _check_controllable(A, B, q1_ref)
    K = place_linear(A, B)
    eq = upright_equilibrium(q1_ref, params)
    K_a, h = place_integral(A, B), conditional_output(A, B, K)
    for array in (K, K_a, h):
        array.setflags(write=False)
    return BalanceGains((eq.q1, eq.q2), eq.voltage, K, K_a, h, k, 'model')


def thesis_gains(params: PendubotParams = NOMINAL) -> BalanceGains:
    """Appendix A's gains verbatim at q1 = 75 deg, q2 = 15 deg (u_e as printed, 0.5296 V)."""
    eq = upright_equilibrium(THESIS_TARGET_Q1, params)
    return BalanceGains((eq.q1, eq.q2), THESIS_HOLDING_VOLTAGE, THESIS_LINEAR_K.copy(),
                        THESIS_INTEGRAL_K.copy(), THESIS_CONDITIONAL_H.copy(), CONDITIONAL_K,
                        'thesis')


def gains_for(source: str, q1_ref: float, params: PendubotParams = NOMINAL) -> BalanceGains:
    """Gains from ``source`` ('thesis' or 'model') for the target q1_ref [rad].

    The thesis's gains exist only for its own target (75 deg); asking for them elsewhere
    raises ValueError.
    """
    if source == 'model':
        return design_gains(q1_ref, params)
    if source == 'thesis':
        if abs(q1_ref - THESIS_TARGET_Q1) > 1e-9:
            raise ValueError('the thesis gains exist only for q1 = 75 deg; '
                             "use gain source 'model' for other targets")
        return thesis_gains(params)
    raise ValueError(f'unknown gain source {source!r}; expected one of {GAIN_SOURCES}')
