"""Balance laws and the generic conditional integrator (thesis chapter 2)."""

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pendubot_controller.gains import BalanceGains, design_gains, thesis_gains
from pendubot_controller.law_api import LawSpecError, build_law, law_values, make_context
from pendubot_controller.laws import (
    ConditionalIntegrator,
    ConditionalLaw,
    IntegralLaw,
    NoneLaw,
    check_mu,
    unit_saturation,
)
from pendubot_model.model import NOMINAL

from testkit.core import BALANCE, lab_run

finite = st.floats(-100.0, 100.0, allow_nan=False)


# ------------------------------------------------------------------------- saturation
@settings(max_examples=300, deadline=None)
@given(finite)
def test_scalar_saturation_is_clipping_to_one(z):
    assert unit_saturation(z) == min(max(z, -1.0), 1.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(finite, min_size=2, max_size=4))
def test_vector_saturation_is_z_over_norm_outside_the_unit_ball(z):
    z = np.array(z)
    phi = unit_saturation(z)
    norm = np.linalg.norm(z)
    if norm > 1.0:
        np.testing.assert_allclose(phi, z / norm, rtol=1e-12)
        assert np.linalg.norm(phi) == pytest.approx(1.0)
    else:
        np.testing.assert_array_equal(phi, z)


def test_vector_saturation_keeps_the_direction_not_each_component():
    phi = unit_saturation(np.array([3.0, 4.0]))
    np.testing.assert_allclose(phi, [0.6, 0.8])  # clipping would have given (1, 1)


# ------------------------------------------------------------- conditional integrator
@settings(max_examples=300, deadline=None)
@given(mu=st.floats(0.01, 5.0), gamma=st.floats(0.1, 10.0), dt_fraction=st.floats(0.001, 1.0),
       sigma0=finite, ys=st.lists(finite, min_size=1, max_size=60))
def test_sigma_never_leaves_mu_scalar(mu, gamma, dt_fraction, sigma0, ys):
    ci = ConditionalIntegrator(mu, gamma, sigma0)
    dt = dt_fraction / gamma
    assert abs(ci.sigma) <= mu * (1 + 1e-12)
    for y in ys:
        assert abs(ci.output(y, 3.0)) <= 3.0
        ci.advance(y, dt)
        assert abs(ci.sigma) <= mu * (1 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(mu=st.floats(0.01, 5.0), dt=st.floats(0.0001, 1.0),
       ys=st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=40))
def test_sigma_never_leaves_mu_vector(mu, dt, ys):
    ci = ConditionalIntegrator(mu, 1.0, sigma0=np.zeros(3))
    for y in ys:
        assert np.linalg.norm(ci.output(np.array(y), 2.0)) <= 2.0 * (1 + 1e-12)
        ci.advance(np.array(y), dt)
        assert np.linalg.norm(ci.sigma) <= mu * (1 + 1e-12)


def test_initial_sigma_is_clipped_into_mu():
    assert ConditionalIntegrator(0.25, 1.0, sigma0=3.0).sigma == pytest.approx(0.25)
    ci = ConditionalIntegrator(0.5, 1.0, sigma0=np.array([3.0, 4.0]))
    np.testing.assert_allclose(ci.sigma, [0.3, 0.4])


def test_inside_the_boundary_layer_sigma_integrates_y():
    # |y + sigma| <= mu: sigma' = -sigma + (y + sigma) = y.
    ci = ConditionalIntegrator(1.0, 1.0)
    for _ in range(100):
        ci.advance(0.002, 0.01)
    assert float(ci.sigma) == pytest.approx(0.002, rel=1e-9)


def rk4(f, x, u, h):
    k1 = f(x, u)
    k2 = f(x + h / 2 * k1, u)
    k3 = f(x + h / 2 * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def chapter_2_plant(x, u):
    """x1' = -x1 - x2, x2' = x1 + u + 1 (docs/design.md)."""
    return np.array([-x[0] - x[1], x[0] + u + 1.0])


def chapter_2_run(mu, with_integrator, duration=15.0, dt=5e-4):
    """u = -(2|x2| + |x1| + 2.2) sat((x2 + sigma) / mu), held over each dt; x(0) = (0, -20)."""
    x = np.array([0.0, -20.0])
    ci = ConditionalIntegrator(mu, 1.0, sigma0=0.0)
    xs, sigmas, us = [x], [], []
    for _ in range(int(round(duration / dt))):
        k = 2 * abs(x[1]) + abs(x[0]) + 2.2
        if with_integrator:
            u = float(ci.output(x[1], k))
            ci.advance(x[1], dt)
            sigmas.append(float(ci.sigma))
        else:
            u = -k * min(max(x[1] / mu, -1.0), 1.0)
        us.append(u)
        x = rk4(chapter_2_plant, x, u, dt)
        xs.append(x)
    return np.array(xs), np.array(sigmas), np.array(us)


MUS = (1.0, 0.5, 0.25, 0.1)


@pytest.fixture(scope='module')
def chapter_2():
    return {mu: (chapter_2_run(mu, True), chapter_2_run(mu, False)) for mu in MUS}


def test_chapter_2_integrator_approaches_the_plain_loop_as_mu_shrinks(chapter_2):
    gaps = []
    for mu in MUS:
        (x_ci, _, _), (x_sat, _, _) = chapter_2[mu]
        gaps.append(np.abs(x_ci - x_sat).max())
    print('chapter 2, max |x_ci - x_sat| for mu = 1, 0.5, 0.25, 0.1:',
          ', '.join(f'{g:.3f}' for g in gaps))
    assert all(a > b for a, b in zip(gaps, gaps[1:], strict=False))
    # The gap is about 0.4 mu: the integrator's state is bounded by mu.
    for mu, gap in zip(MUS, gaps, strict=True):
        assert 0.3 * mu < gap < 0.6 * mu


@pytest.mark.parametrize('mu', MUS)
def test_chapter_2_integrator_brings_x_to_zero(chapter_2, mu):
    (x_ci, sigma, u), _ = chapter_2[mu]
    assert np.abs(x_ci[-1]).max() < 1e-4
    # At rest the law cancels the constant 1: u = -1, sigma = mu / k with k = 2.2.
    assert u[-1] == pytest.approx(-1.0, abs=1e-3)
    assert sigma[-1] == pytest.approx(mu / 2.2, rel=1e-3)


@pytest.mark.parametrize('mu', MUS)
def test_chapter_2_plain_saturation_stops_short_of_zero(chapter_2, mu):
    _, (x_sat, _, _) = chapter_2[mu]
    # Steady state with x1 = -x2 and the law inside its boundary layer:
    # x2 (1 + (3 x2 + 2.2) / mu) = 1.
    x2 = (-(1 + 2.2 / mu) + math.sqrt((1 + 2.2 / mu) ** 2 + 12 / mu)) / (6 / mu)
    np.testing.assert_allclose(x_sat[-1], [-x2, x2], rtol=1e-3)
    assert x2 > 0.04


@pytest.mark.parametrize('mu', MUS)
def test_chapter_2_sigma_stays_within_mu(chapter_2, mu):
    (_, sigma, _), _ = chapter_2[mu]
    assert np.abs(sigma).max() <= mu * (1 + 1e-12)


def test_vector_conditional_integrator_rejects_a_constant_disturbance():
    # x' = u + d in the plane, y = x, u = -k phi((y + sigma) / mu): sigma -> mu d / k.
    mu, k, dt = 0.2, 2.0, 1e-3
    d = np.array([0.5, -0.3])
    ci = ConditionalIntegrator(mu, 1.0, sigma0=np.zeros(2))
    x = np.array([1.0, 2.0])
    for _ in range(20_000):
        u = ci.output(x, k)
        ci.advance(x, dt)
        assert np.linalg.norm(ci.sigma) <= mu * (1 + 1e-12)
        x = x + dt * (u + d)
    np.testing.assert_allclose(x, 0.0, atol=1e-6)
    np.testing.assert_allclose(ci.sigma, mu * d / k, rtol=1e-5)


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('mu', [0.25, 0.15])
def test_sigma_within_mu_at_every_step_of_the_closed_loop(mu):
    trajectory = lab_run('conditional', mu)
    balance = trajectory.phase == BALANCE
    assert balance.sum() > 0.9 * len(balance)
    sigma = trajectory.sigma[balance]
    assert np.all(np.isfinite(sigma))
    assert np.abs(sigma).max() <= mu * (1 + 1e-12)
    assert np.all(np.isnan(trajectory.sigma[~balance]))


# ----------------------------------------------------------------------- balance laws
GAINS = thesis_gains()


def make_law(name: str, gains: BalanceGains = GAINS, mu: float = 0.25):
    """The registered law ``name`` built for ``gains`` as the supervisor builds it."""
    given = {'mu': mu} if name == 'conditional' else {}
    return build_law(name, make_context(gains, NOMINAL, 0.002), law_values(name, given))


def test_linear_law_is_minus_k_e_plus_u_e():
    e = np.array([0.01, -0.2, -0.03, 0.5])
    law = make_law('none')
    assert law.output(e) == pytest.approx(0.5296 + np.dot([16.4615, 3.1287, 16.242, 2.0658],
                                                           e))
    assert law.output(np.zeros(4)) == 0.5296


def test_integral_law_integrates_the_q1_error():
    law = make_law('integral')
    e = np.array([0.02, 0.0, -0.02, 0.0])
    for _ in range(500):
        law.advance(e, 0.002)
    assert law.zeta == pytest.approx(0.02)
    assert law.output(np.zeros(4)) == pytest.approx(0.5296 + 23.3882 * 0.02)


def test_conditional_law_is_minus_k_sat_of_y_plus_sigma_over_mu():
    law = make_law('conditional', mu=0.25)
    e = np.array([0.01, -0.05, -0.02, 0.1])
    y = float(GAINS.h @ e)
    assert law.output(e) == pytest.approx(-3.0 * min(max(y / 0.25, -1), 1))
    assert law.output(np.array([1.0, 0.0, 0.0, 0.0])) == pytest.approx(3.0)


def balance_errors():
    """A few balance errors e (4,) seen in a real run with the linear law."""
    trajectory = lab_run('none', 0.25)
    model = design_gains()
    index = np.flatnonzero(trajectory.phase == BALANCE)[[5, 200, 3000, -1]]
    return [np.array([trajectory.xhat[i, 0] - model.q_ref[0], trajectory.xhat[i, 1],
                      trajectory.xhat[i, 2] - model.q_ref[1], trajectory.xhat[i, 3]])
            for i in index]


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('source', ['none', 'integral', 'conditional'])
@pytest.mark.parametrize('target', ['integral', 'conditional'])
def test_match_output_makes_a_switched_law_continue_with_the_same_output(source, target):
    for e in balance_errors():
        old = make_law(source, GAINS, 0.25)
        if source == 'integral':
            old.match_output(2.1, e)  # holding against d = -1.6 V: u_e + 1.6
        for _ in range(10):  # give the old law some history
            old.advance(e, 0.002)
        u = old.output(e)
        new = make_law(target, GAINS, 0.15)
        new.match_output(u, e)
        if target == 'conditional':
            assert abs(u) < GAINS.k  # within what the conditional law can produce
        assert new.output(e) == pytest.approx(u, abs=1e-9)


def test_conditional_match_output_saturates_beyond_k():
    law = make_law('conditional', mu=0.25)
    e = np.zeros(4)
    law.match_output(5.0, e)
    assert law.output(e) == pytest.approx(3.0)
    assert abs(float(law.integrator.sigma)) <= 0.25


def test_changing_mu_keeps_the_conditional_output_at_zero_output_error():
    # set_mu keeps sigma / mu, which keeps the output where y = h . e = 0.
    law = make_law('conditional', mu=0.25)
    e = np.array([0.005, 0.0, -0.004, 0.0])
    for _ in range(300):
        law.advance(e, 0.002)
    e0 = np.zeros(4)
    before = law.output(e0)
    assert before != 0.0
    law.set_parameters(mu=0.15)
    assert law.integrator.mu == 0.15
    assert law.output(e0) == pytest.approx(before, abs=1e-12)


def test_the_registry_builds_each_built_in_law():
    for mode, cls in (('none', NoneLaw), ('integral', IntegralLaw),
                      ('conditional', ConditionalLaw)):
        assert isinstance(make_law(mode), cls)


@pytest.mark.parametrize('mode', ['None', 'pid', 'Conditional', 'linear'])
def test_unknown_law_names_are_refused_with_the_registered_ones(mode):
    with pytest.raises(LawSpecError, match='unknown name.*registered: .*conditional'):
        make_law(mode)


@pytest.mark.parametrize('mu', [0.0, -0.25, math.nan, math.inf, True, '0.25', None])
def test_bad_mu_is_refused(mu):
    with pytest.raises(ValueError):
        check_mu(mu)
    with pytest.raises(ValueError):
        ConditionalIntegrator(mu, 1.0)
    law = make_law('conditional', mu=0.25)
    with pytest.raises(ValueError):
        law.set_parameters(mu=mu)
    assert law.integrator.mu == 0.25


@pytest.mark.parametrize('gamma', [0.0, -1.0, math.nan])
def test_bad_gamma_is_refused(gamma):
    with pytest.raises(ValueError):
        ConditionalIntegrator(0.25, gamma)


# ------------------------------------------------------------------- the per-sample step
def bits(*values: float) -> bytes:
    """The IEEE doubles' bytes: equal only for the same bits (signed zeros, nan)."""
    return struct.pack(f'<{len(values)}d', *values)


@pytest.mark.parametrize('mode', ['none', 'integral', 'conditional'])
@pytest.mark.parametrize('source', ['thesis', 'model'])
@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-5.0, 5.0), st.floats(-0.5, 0.5),
                          st.floats(-5.0, 5.0)), min_size=1, max_size=40),
       st.floats(1e-4, 0.01))
def test_step_is_output_then_advance_with_the_same_bits(mode, source, errors, dt):
    gains = thesis_gains() if source == 'thesis' else design_gains()
    stepped, reference = make_law(mode, gains, 0.1), make_law(mode, gains, 0.1)
    for e in errors:
        u = reference.output(e)
        reference.advance(e, dt)
        assert bits(stepped.step(e, dt)) == bits(u)
        assert stepped.state().keys() == reference.state().keys()
        assert bits(*stepped.state().values()) == bits(*reference.state().values())


def test_the_vector_integrators_step_is_output_then_advance():
    stepped, reference = ConditionalIntegrator(0.3, 2.0), ConditionalIntegrator(0.3, 2.0)
    stepped.sigma, reference.sigma = np.zeros(2), np.zeros(2)
    for y in ([0.1, -0.2], [0.5, 0.4], [-0.05, 0.01], [2.0, -3.0]):
        u = reference.output(np.array(y), 1.5)
        reference.advance(np.array(y), 0.01)
        np.testing.assert_array_equal(stepped.step(np.array(y), 1.5, 0.01), u)
        np.testing.assert_array_equal(stepped.sigma, reference.sigma)
