"""The example law's LQR design (examples/pendubot_example_laws) against independent checks:
SciPy's Riccati solver, the closed-loop eigenvalues, the Riccati residual, a closed form,
and the same bits under every BLAS kernel and SIMD setting."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from pendubot_example_laws.lqr_design import (
    is_positive_definite,
    riccati_residual,
    solve_lqr,
    solve_symmetric_lyapunov,
)
from pendubot_example_laws.lqr_integral import (
    LqrIntegralLaw,
    augmented_system,
    lqr_integral_design,
    weight_matrix,
)
from pendubot_model.model import NOMINAL, THESIS_TARGET_Q1
from pendubot_model.portable_linalg import solve_lyapunov

from testkit.environments import ENVIRONMENTS, NOT_RUN

DEFAULTS = {p.name: p.default for p in LqrIntegralLaw.parameters}
RANGES = {p.name: p.float_range for p in LqrIntegralLaw.parameters}
#: The weights at every corner of the declared ranges, and the defaults.
CORNERS = [dict(zip(RANGES, corner, strict=True))
           for corner in itertools.product(*RANGES.values())]


def designed(q1_ref: float = THESIS_TARGET_Q1, **weights: float):
    w = {**DEFAULTS, **weights}
    return lqr_integral_design(q1_ref, NOMINAL, w['q_angle'], w['q_rate'], w['q_integral'], w['r'])


def scipy_design(q1_ref: float, w: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(P: (5, 5), K: (5,)) from LAPACK's Schur method, for the same problem."""
    a, b = augmented_system(q1_ref, NOMINAL)
    A, B = np.array(a), np.array(b).reshape(5, 1)
    Q = np.array(weight_matrix(w['q_angle'], w['q_rate'], w['q_integral']))
    P = scipy.linalg.solve_continuous_are(A, B, Q, np.array([[w['r']]]))
    return P, (B.T @ P).ravel() / w['r']


@pytest.mark.parametrize('weights', [{}, *CORNERS], ids=lambda w: str(w) if w else 'defaults')
def test_the_design_is_scipys_riccati_solution_and_stabilises(weights: dict) -> None:
    w = {**DEFAULTS, **weights}
    design = designed(**w)
    P_ref, K_ref = scipy_design(THESIS_TARGET_Q1, w)
    K, P = np.array(design.K), np.array(design.P)
    assert np.max(np.abs(K - K_ref)) <= 1e-8 * np.max(np.abs(K_ref))
    assert np.max(np.abs(P - P_ref)) <= 1e-8 * np.max(np.abs(P_ref))
    a, b = augmented_system(THESIS_TARGET_Q1, NOMINAL)
    A, B = np.array(a), np.array(b).reshape(5, 1)
    assert np.max(np.linalg.eigvals(A - B @ K.reshape(1, 5)).real) < 0.0
    residual = np.array(riccati_residual(a, b, weight_matrix(w['q_angle'], w['q_rate'],
                                                             w['q_integral']), w['r'],
                                         [list(row) for row in design.P]))
    scale = np.max(np.abs(A.T @ P)) + np.max(np.abs(P @ B @ B.T @ P)) / w['r']
    assert np.max(np.abs(residual)) <= 1e-10 * scale
    assert np.all(np.linalg.eigvalsh(P) > 0.0) and np.array_equal(P, P.T)
    assert design.iterations < 40


def test_the_integral_gain_has_its_closed_form() -> None:
    # The Riccati equation's (z, z) entry, z being an integrator that u does not drive:
    # q_integral - r K_z^2 = 0, and K_z < 0 stabilises.
    for w in [DEFAULTS, *CORNERS]:
        assert designed(**w).K[4] == pytest.approx(-math.sqrt(w['q_integral'] / w['r']),
                                                   rel=1e-9)


def test_the_default_weights_place_every_pole_between_4_and_16_per_second() -> None:
    # The thesis's integral design has its poles at -4.88 ... -23.67 1/s.
    a, b = augmented_system(THESIS_TARGET_Q1, NOMINAL)
    poles = np.linalg.eigvals(np.array(a) - np.outer(b, designed().K))
    assert np.all(poles.real < -4.0) and np.all(np.abs(poles) < 16.0)


@pytest.mark.parametrize('q1_deg', [45.0, 110.0])
def test_other_targets_on_the_manifold_are_designed_too(q1_deg: float) -> None:
    q1_ref = math.radians(q1_deg)
    _, K_ref = scipy_design(q1_ref, DEFAULTS)
    K = np.array(designed(q1_ref).K)
    assert np.max(np.abs(K - K_ref)) <= 1e-8 * np.max(np.abs(K_ref))


def test_a_start_that_does_not_stabilise_is_refused() -> None:
    a, b = augmented_system(THESIS_TARGET_Q1, NOMINAL)
    q = weight_matrix(1.0, 0.0, 100.0)
    with pytest.raises(ValueError, match='start gains do not stabilise'):
        solve_lqr(a, b, q, 1.0, [0.0] * 5)
    with pytest.raises(ValueError, match='r must be a positive'):
        solve_lqr(a, b, q, 0.0, list(designed().K))


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_the_symmetric_lyapunov_solve_is_scipys_and_the_kronecker_forms(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((5, 5))
    a -= (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(5)  # Hurwitz
    m = rng.standard_normal((5, 5))
    q = m @ m.T
    p = np.array(solve_symmetric_lyapunov(a.tolist(), q.tolist()))
    assert np.array_equal(p, p.T)
    np.testing.assert_allclose(p, scipy.linalg.solve_continuous_lyapunov(a.T, -q),
                               rtol=1e-10, atol=1e-12 * np.max(np.abs(p)))
    np.testing.assert_allclose(p, solve_lyapunov(a.tolist(), q.tolist()), rtol=1e-10,
                               atol=1e-12 * np.max(np.abs(p)))


def test_positive_definiteness_is_judged_by_cholesky() -> None:
    assert is_positive_definite([[2.0, 1.0], [1.0, 2.0]])
    assert not is_positive_definite([[1.0, 2.0], [2.0, 1.0]])
    assert not is_positive_definite([[0.0, 0.0], [0.0, 1.0]])


DESIGN_AND_RUN = """
import json
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_example_laws.lqr_integral import lqr_integral_design
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_model.model import NOMINAL, THESIS_TARGET_Q1
from pendubot_model.portable_linalg import solve_lyapunov
design = lqr_integral_design(THESIS_TARGET_Q1, NOMINAL, 1.0, 0.0, 100.0, 1.0)
run = simulate(LoopConfig(duration=4.0, supervisor=SupervisorSettings(
    integrator_mode='lqr_integral', disturbance_voltage=-1.6)))
print(json.dumps({'K': [k.hex() for k in design.K], 'digest': run.digest()}))
"""


@pytest.fixture(scope='module')
def environment_results() -> dict[str, dict]:
    results = {}
    for name, changes in ENVIRONMENTS.items():
        env = {k: v for k, v in os.environ.items()
               if k not in ('OPENBLAS_CORETYPE', 'NPY_DISABLE_CPU_FEATURES')}
        out = subprocess.run([sys.executable, '-c', DESIGN_AND_RUN], env={**env, **changes},
                             capture_output=True, text=True, timeout=600, check=False)
        assert out.returncode == 0, out.stderr[-2000:]
        results[name] = json.loads(out.stdout.strip().splitlines()[-1])
    return results


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('environment', [*ENVIRONMENTS, *NOT_RUN])
def test_the_gains_and_a_run_have_the_same_bits_under_every_blas_and_simd_setting(
        environment: str, environment_results) -> None:
    if environment in NOT_RUN:
        pytest.skip(f'{environment}: {NOT_RUN[environment]}')
    assert environment_results[environment] == environment_results['defaults']
    assert environment_results['defaults']['K'] == [k.hex() for k in designed().K]
