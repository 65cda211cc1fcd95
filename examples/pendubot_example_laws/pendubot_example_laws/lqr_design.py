"""LQR design for a single input, in portable arithmetic (the same bits on any machine).

The algebraic Riccati equation of the infinite-horizon LQR problem, for x' = A x + b u
with the cost integral of (x^T Q x + r u^2) dt,

    A^T P + P A - P b b^T P / r + Q = 0,          u = -K x,  K = b^T P / r,

is solved by Kleinman's Newton iteration: from gains K_0 with A - b K_0 Hurwitz,

    (A - b K_i)^T P_i + P_i (A - b K_i) = -(Q + r K_i^T K_i),    K_{i+1} = b^T P_i / r.

Every K_i is stabilising, P_i decreases monotonically to the stabilising solution P, and
the convergence is quadratic near it (Kleinman, IEEE TAC 13, 1968). Each step is one
Lyapunov equation, solved for the n (n + 1) / 2 entries of the symmetric P by
`pendubot_model.portable_linalg.solve` (IEEE-754 + - * / in a fixed order, no
LAPACK/BLAS), so K has the same bits on every CPU. For n = 5 that is 15 unknowns where
`portable_linalg.solve_lyapunov`'s Kronecker form has 25: a design takes a fifth of the
time, and a weight changed while the arm balances in real time holds the controller up
for milliseconds, not tens of them.

Matrices are lists of rows of floats (portable_linalg's form); sizes are small (n = 5).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

from pendubot_model.portable_linalg import (
    Matrix,
    Vector,
    add,
    matmul,
    matvec,
    solve,
    to_matrix,
    transpose,
)

#: Relative change of K at which the iteration has converged (a few ulps of K's entries).
GAIN_TOLERANCE = 1e-13
#: Below this relative change the iteration is quadratic: a step that no longer halves
#: the change is at the rounding floor of the Lyapunov solves (about 1e-8 at the extreme
#: weights), converged.
ROUNDING_FLOOR = 1e-6
#: Newton steps at most; from a stabilising start it converges in far fewer.
MAX_ITERATIONS = 100


@dataclass(frozen=True)
class LqrDesign:
    """A solved LQR problem: gains K: (n,) [u = -K x], the Riccati solution P: (n, n),
    and the number of Newton steps it took."""

    K: tuple[float, ...]
    P: tuple[tuple[float, ...], ...]
    iterations: int


def closed_loop(a: Matrix, b: Sequence[float], k: Sequence[float]) -> Matrix:
    """A - b K: (n, n), for a: (n, n), b: (n,), k: (n,)."""
    return [[a_ij - b_i * k_j for a_ij, k_j in zip(row, k, strict=True)]
            for row, b_i in zip(a, b, strict=True)]


def solve_symmetric_lyapunov(a: Matrix, q: Matrix) -> Matrix:
    """P: (n, n) symmetric with a^T P + P a = -q (q: (n, n) symmetric, a Hurwitz).

    The equations of the upper triangle i <= j, in the unknowns P[i][j], i <= j (row by
    row): sum_k a[k][i] P[k][j] + P[i][k] a[k][j] = -q[i][j]. ValueError if singular
    (a has eigenvalues l_i + l_j = 0).
    """
    n = len(a)
    upper = [(i, j) for i in range(n) for j in range(i, n)]
    unknown = {}  # (i, j) and (j, i) -> the index of P[i][j] among the unknowns
    for m, (i, j) in enumerate(upper):
        unknown[i, j] = unknown[j, i] = m
    rows: Matrix = []
    rhs: Vector = []
    for i, j in upper:
        row = [0.0] * len(upper)
        for k in range(n):
            row[unknown[k, j]] += a[k][i]
            row[unknown[i, k]] += a[k][j]
        rows.append(row)
        rhs.append(-q[i][j])
    p = solve(rows, rhs)
    return [[p[unknown[i, j]] for j in range(n)] for i in range(n)]


def is_positive_definite(p: Matrix) -> bool:
    """True if the symmetric p: (n, n) is positive definite (its Cholesky factor exists)."""
    n = len(p)
    low: Matrix = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = p[i][j]
            for k in range(j):
                s -= low[i][k] * low[j][k]
            if i == j:
                if not s > 0.0:
                    return False
                low[i][i] = math.sqrt(s)
            else:
                low[i][j] = s / low[j][j]
    return True


def riccati_residual(a: Matrix, b: Sequence[float], q: Matrix, r: float, p: Matrix) -> Matrix:
    """A^T P + P A - P b b^T P / r + Q: (n, n); zero for the Riccati solution."""
    pb = matvec(p, b)
    at_p = matmul(transpose(a), p)
    lhs = add(at_p, transpose(at_p))  # P symmetric: P A = (A^T P)^T
    return [[lhs[i][j] - pb[i] * pb[j] / r + q[i][j] for j in range(len(p))]
            for i in range(len(p))]


def solve_lqr(a: Sequence[Sequence[float]], b: Sequence[float], q: Sequence[Sequence[float]],
              r: float, k0: Sequence[float]) -> LqrDesign:
    """The LQR gains for x' = a x + b u, cost x^T q x + r u^2, by Kleinman's iteration.

    a: (n, n); b: (n,); q: (n, n) symmetric positive semi-definite with (a, q) detectable;
    r > 0; k0: (n,) stabilising start gains (a - b k0 Hurwitz). Raises ValueError if r is
    not positive, if a step's P is not positive definite (k0 does not stabilise the
    system, or q is too poorly observed) or if it does not converge.
    """
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f'r must be a positive finite number, got {r!r}')
    a, q = to_matrix(a), to_matrix(q)
    b = [float(v) for v in b]
    k: Vector = [float(v) for v in k0]
    n = len(a)
    last_change = math.inf
    for iteration in range(1, MAX_ITERATIONS + 1):
        weight = [[q[i][j] + r * k[i] * k[j] for j in range(n)] for i in range(n)]
        try:  # singular: A - b K has eigenvalues l_i + l_j = 0, so it is not Hurwitz
            p = solve_symmetric_lyapunov(closed_loop(a, b, k), weight)
        except ValueError:
            p = None
        if p is None or not is_positive_definite(p):
            raise ValueError(f'Newton step {iteration} has no positive definite P: the start '
                             'gains do not stabilise the system, or the weights leave a mode '
                             'unseen')
        k_next = [v / r for v in matvec(p, b)]
        size = max(abs(v) for v in k_next) or 1.0
        change = max(abs(x - y) for x, y in zip(k_next, k, strict=True)) / size
        k = k_next
        if change <= GAIN_TOLERANCE or (change < ROUNDING_FLOOR
                                        and change > 0.5 * last_change):
            return LqrDesign(tuple(k), tuple(tuple(row) for row in p), iteration)
        last_change = change
    raise ValueError(f'the Riccati iteration did not converge in {MAX_ITERATIONS} steps')
