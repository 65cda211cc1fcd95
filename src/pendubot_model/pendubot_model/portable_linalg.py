"""Small dense linear algebra in plain Python floats, in a fixed order of operations.

The lab's set-up results that feed the per-sample path (the observer's exact one-interval
map, gains designed from the model) are computed here rather than with LAPACK/BLAS: a BLAS
kernel chosen by CPU (OpenBLAS picks one per processor) or a SIMD-dispatched reduction
rounds differently from machine to machine, and the quantised closed loop turns one ulp
into another trajectory. Every function below uses only IEEE-754 +, -, *, / and sqrt on
doubles in an order fixed by the code, so it gives the same bits on any machine.

Matrices are lists of rows (n, m) of floats; vectors are lists (n,). Sizes are small
(n <= 16): the algorithms are the textbook ones, chosen for clarity, not speed.
"""

from __future__ import annotations

from collections.abc import Sequence

Matrix = list[list[float]]
Vector = list[float]


def to_matrix(a: Sequence[Sequence[float]]) -> Matrix:
    """A copy of ``a`` as a list of rows of Python floats."""
    return [[float(v) for v in row] for row in a]


def identity(n: int) -> Matrix:
    """The (n, n) identity."""
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def matmul(a: Matrix, b: Matrix) -> Matrix:
    """a @ b for a: (n, k), b: (k, m); each entry summed over k in index order."""
    cols = list(zip(*b, strict=True))
    return [[_dot(row, col) for col in cols] for row in a]


def matvec(a: Matrix, x: Sequence[float]) -> Vector:
    """a @ x for a: (n, k), x: (k,)."""
    return [_dot(row, x) for row in a]


def _dot(u: Sequence[float], v: Sequence[float]) -> float:
    total = 0.0
    for a, b in zip(u, v, strict=True):
        total += a * b
    return total


def add(a: Matrix, b: Matrix, scale: float = 1.0) -> Matrix:
    """a + scale * b, entry by entry."""
    return [[x + scale * y for x, y in zip(ra, rb, strict=True)] for ra, rb in
            zip(a, b, strict=True)]


def scaled(a: Matrix, scale: float) -> Matrix:
    """scale * a."""
    return [[scale * x for x in row] for row in a]


def transpose(a: Matrix) -> Matrix:
    """a^T."""
    return [list(col) for col in zip(*a, strict=True)]


def expm(a: Matrix, terms: int = 18) -> Matrix:
    """Matrix exponential of a: (n, n) by scaling and squaring a Taylor series.

    a is halved s times until its infinity norm is at most 0.5, the series is summed
    to ``terms`` terms in Horner form (truncation below 0.5^19 / 19! relative), and the
    result squared s times.
    """
    n = len(a)
    norm = max(sum(abs(v) for v in row) for row in a)
    s = 0
    while norm > 0.5:
        norm *= 0.5
        s += 1
    x = scaled(a, 0.5 ** s)
    result = identity(n)
    for j in range(terms, 0, -1):  # I + x/1 (I + x/2 (I + ... (I + x/terms)))
        result = add(identity(n), matmul(x, result), 1.0 / j)
    for _ in range(s):
        result = matmul(result, result)
    return result


def solve(a: Matrix, b: Sequence[float]) -> Vector:
    """x with a x = b, a: (n, n); Gaussian elimination with partial pivoting.

    Raises ValueError for a singular a.
    """
    n = len(a)
    m = [list(row) + [float(v)] for row, v in zip(a, b, strict=True)]
    scale = max(max(abs(v) for v in row[:n]) for row in m) or 1.0
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(m[r][col]))
        if abs(m[pivot][col]) <= 1e-14 * scale:
            raise ValueError('matrix is singular to working precision')
        m[col], m[pivot] = m[pivot], m[col]
        for r in range(col + 1, n):
            f = m[r][col] / m[col][col]
            if f != 0.0:
                m[r] = [x - f * y for x, y in zip(m[r], m[col], strict=True)]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (m[r][n] - _dot(m[r][r + 1:n], x[r + 1:])) / m[r][r]
    return x


def poly_from_roots(roots: Sequence[complex]) -> Vector:
    """Real coefficients (n + 1,), highest power first (leading 1), of prod (s - r).

    Complex roots must come in conjugate pairs; the imaginary residue is dropped.
    """
    coeffs = [complex(1.0)]
    for r in roots:
        coeffs = [c - r * p for c, p in zip(coeffs + [0j], [0j] + coeffs, strict=True)]
    return [c.real for c in coeffs]


def place_single_input(a: Matrix, b: Sequence[float], poles: Sequence[complex]) -> Vector:
    """K: (n,) placing the eigenvalues of a - b K at ``poles`` (Ackermann's formula).

    a: (n, n), b: (n,). K = e_n^T C^-1 p(a) with C = [b, a b, ..., a^(n-1) b] the
    controllability matrix and p the polynomial with the given roots.
    """
    n = len(a)
    columns = [list(map(float, b))]
    for _ in range(n - 1):
        columns.append(matvec(a, columns[-1]))
    ctrb = transpose(columns)
    # w^T = e_n^T C^-1  <=>  C^T w = e_n
    w = solve(transpose(ctrb), [0.0] * (n - 1) + [1.0])
    coeffs = poly_from_roots(poles)
    p_of_a = scaled(identity(n), coeffs[-1])
    power = identity(n)
    for c in reversed(coeffs[:-1]):
        power = matmul(power, a)
        p_of_a = add(p_of_a, power, c)
    return [_dot(w, col) for col in zip(*p_of_a, strict=True)]


def solve_lyapunov(a: Matrix, q: Matrix) -> Matrix:
    """P: (n, n) with a^T P + P a = -q (continuous Lyapunov equation, a Hurwitz).

    Solved as the n^2 linear equations of its Kronecker form.
    """
    n = len(a)
    rows: Matrix = []
    rhs: Vector = []
    for i in range(n):
        for j in range(n):
            # (a^T P + P a)[i][j] = sum_k a[k][i] P[k][j] + P[i][k] a[k][j]
            row = [0.0] * (n * n)
            for k in range(n):
                row[k * n + j] += a[k][i]
                row[i * n + k] += a[k][j]
            rows.append(row)
            rhs.append(-q[i][j])
    p = solve(rows, rhs)
    return [p[i * n:(i + 1) * n] for i in range(n)]
