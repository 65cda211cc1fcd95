"""The fixed-order linear algebra against LAPACK (scipy) and against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm
from scipy.linalg import solve_continuous_lyapunov
from scipy.signal import place_poles

from pendubot_model import portable_linalg as pl


def random_matrix(seed: int, n: int, scale: float = 1.0) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((n, n)) * scale


@pytest.mark.parametrize('seed, n, scale', [(0, 2, 0.1), (1, 4, 1.0), (2, 5, 30.0),
                                            (3, 3, 200.0)])
def test_expm_equals_scipy(seed: int, n: int, scale: float) -> None:
    a = random_matrix(seed, n, scale / n)
    ours = np.array(pl.expm(pl.to_matrix(a)))
    ref = scipy_expm(a)
    assert np.max(np.abs(ours - ref)) <= 1e-11 * max(1.0, np.max(np.abs(ref)))


def test_expm_of_a_double_pole_has_its_closed_form() -> None:
    # [[-l, 1], [0, -l]]: exp = e^{-l t} [[1, t], [0, 1]]
    lam, t = 125.0, 0.002
    e = pl.expm([[-lam * t, t], [0.0, -lam * t]])
    assert e[0][0] == pytest.approx(math.exp(-lam * t), rel=1e-14)
    assert e[0][1] == pytest.approx(t * math.exp(-lam * t), rel=1e-13)
    assert e[1][0] == 0.0


def test_solve_equals_numpy_and_refuses_a_singular_matrix() -> None:
    a = random_matrix(4, 6)
    b = np.arange(6.0)
    np.testing.assert_allclose(pl.solve(pl.to_matrix(a), b), np.linalg.solve(a, b),
                               rtol=1e-11, atol=1e-12)
    with pytest.raises(ValueError, match='singular'):
        pl.solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 1.0])


def test_poly_from_roots_of_a_conjugate_pair() -> None:
    # (s + 1 - 2j)(s + 1 + 2j)(s + 3) = s^3 + 5 s^2 + 11 s + 15
    assert pl.poly_from_roots([-1 + 2j, -1 - 2j, -3]) == [1.0, 5.0, 11.0, 15.0]


def test_ackermann_places_the_poles_as_scipy_does() -> None:
    a = random_matrix(5, 4, 3.0)
    b = np.array([0.0, 1.0, 0.0, -2.0])
    poles = [-10.15 + 7.66j, -10.15 - 7.66j, -8.3, -4.2]
    k = np.array(pl.place_single_input(pl.to_matrix(a), b, poles))
    ref = place_poles(a, b.reshape(4, 1), np.array(poles)).gain_matrix.ravel()
    np.testing.assert_allclose(k, ref, rtol=1e-9)
    eig = np.sort_complex(np.linalg.eigvals(a - np.outer(b, k)))
    np.testing.assert_allclose(eig, np.sort_complex(np.array(poles)), rtol=1e-9)


def test_lyapunov_equals_scipy() -> None:
    a = random_matrix(6, 4) - 4.0 * np.eye(4)  # Hurwitz
    assert np.all(np.linalg.eigvals(a).real < 0)
    q = 0.0206 * np.eye(4)
    p = np.array(pl.solve_lyapunov(pl.to_matrix(a), pl.to_matrix(q)))
    np.testing.assert_allclose(p, solve_continuous_lyapunov(a.T, -q), rtol=1e-10,
                               atol=1e-15)
    np.testing.assert_allclose(a.T @ p + p @ a, -q, atol=1e-14)
