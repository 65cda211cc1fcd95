"""Balance gains: the model design against Appendix A, its poles and Lyapunov output."""

import math

import numpy as np
import pytest

from pendubot_controller.gains import (
    CONDITIONAL_K,
    INTEGRAL_POLES,
    LINEAR_POLES,
    LYAPUNOV_Q,
    conditional_output,
    design_gains,
    gains_for,
    linearised_at,
    thesis_gains,
)

TARGET_Q1 = math.radians(75.0)

# Appendix A as printed, u = G e (docs/design.md).
THESIS_G_LINEAR = np.array([16.4615, 3.1287, 16.242, 2.0658])
THESIS_G_INTEGRAL = np.array([51.5023, 8.6022, 40.0770, 5.1840, 23.3882])
THESIS_Y = 3.5 * np.array([-0.811, -0.145, -0.8045, -0.1])


@pytest.fixture(scope='module')
def model():
    return design_gains(TARGET_Q1)


def augmented(A, B):
    Aa = np.zeros((5, 5))
    Aa[:4, :4] = A
    Aa[4, 0] = 1.0  # zeta' = e1
    return Aa, np.vstack([B, [[0.0]]])


def sorted_poles(values):
    return np.array(sorted(values, key=lambda z: (round(z.real, 6), z.imag)))


def test_thesis_gains_are_appendix_a_verbatim():
    g = thesis_gains()
    np.testing.assert_array_equal(-g.K, THESIS_G_LINEAR)
    np.testing.assert_array_equal(-g.K_a, THESIS_G_INTEGRAL)
    np.testing.assert_array_equal(g.h, THESIS_Y)
    assert g.u_e == 0.5296 and g.k == 3.0 and g.source == 'thesis'
    assert g.q_ref == pytest.approx((TARGET_Q1, math.radians(15.0)))


def test_model_linear_gains_match_the_thesis_within_3_percent(model):
    # Measured: the largest difference is 1.74 % (e4).
    np.testing.assert_allclose(-model.K, THESIS_G_LINEAR, rtol=0.03)
    np.testing.assert_allclose(model.K, [-16.748, -3.172, -16.516, -2.102], atol=1e-3)


def test_model_integral_gains_match_the_thesis_within_3_percent(model):
    # Measured: the largest difference is 1.72 % (e4).
    np.testing.assert_allclose(-model.K_a, THESIS_G_INTEGRAL, rtol=0.03)
    np.testing.assert_allclose(model.K_a, [-52.278, -8.713, -40.767, -5.273, -23.536],
                               atol=1e-3)


def test_conditional_output_matches_the_thesis_within_2_percent_in_norm(model):
    h = model.h
    assert np.linalg.norm(h - THESIS_Y) / np.linalg.norm(THESIS_Y) < 0.02
    np.testing.assert_allclose(h, [-2.831, -0.5055, -2.8125, -0.3764], atol=1e-3)
    relative = np.abs(h / THESIS_Y - 1.0)
    # e1..e3 agree within 0.4 %; the e4 entry alone differs by about 7.5 %
    # (-0.3764 against 3.5 * -0.1 = -0.35): the thesis printed it to one digit.
    assert relative[:3].max() < 0.005
    assert 0.07 < relative[3] < 0.08


def test_model_holding_voltage_and_amplitude(model):
    assert model.u_e == pytest.approx(0.5299, abs=5e-5)
    assert model.k == CONDITIONAL_K == 3.0
    assert model.source == 'model'


def test_linear_closed_loop_eigenvalues_are_the_design_poles(model):
    A, B = linearised_at(TARGET_Q1)
    eig = np.linalg.eigvals(A - B @ model.K.reshape(1, 4))
    np.testing.assert_allclose(sorted_poles(eig), sorted_poles(LINEAR_POLES), rtol=1e-6)
    assert sorted_poles(LINEAR_POLES) == pytest.approx(
        sorted_poles([-10.15 + 7.66j, -10.15 - 7.66j, -8.3, -4.2]))


def test_integral_closed_loop_eigenvalues_are_the_design_poles(model):
    Aa, Ba = augmented(*linearised_at(TARGET_Q1))
    eig = np.linalg.eigvals(Aa - Ba @ model.K_a.reshape(1, 5))
    np.testing.assert_allclose(sorted_poles(eig), sorted_poles(INTEGRAL_POLES), rtol=1e-6)
    assert sorted_poles(INTEGRAL_POLES) == pytest.approx(sorted_poles(
        [-23.67, -6.76 + 5.1844j, -6.76 - 5.1844j, -7.1618, -4.88]))


def test_thesis_gains_stabilise_our_linearisation():
    A, B = linearised_at(TARGET_Q1)
    g = thesis_gains()
    assert np.linalg.eigvals(A - B @ g.K.reshape(1, 4)).real.max() < -3.0
    Aa, Ba = augmented(A, B)
    assert np.linalg.eigvals(Aa - Ba @ g.K_a.reshape(1, 5)).real.max() < -3.0


def test_conditional_output_solves_the_lyapunov_equation(model):
    # Solve (A - BK)^T P + P (A - BK) = -q I independently, via Kronecker products.
    A, B = linearised_at(TARGET_Q1)
    Acl = A - B @ model.K.reshape(1, 4)
    n = 4
    lhs = np.kron(np.eye(n), Acl.T) + np.kron(Acl.T, np.eye(n))
    P = np.linalg.solve(lhs, -LYAPUNOV_Q * np.eye(n).reshape(-1, order='F'))
    P = P.reshape(n, n, order='F')
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert np.linalg.eigvalsh(P).min() > 0
    np.testing.assert_allclose(model.h, (2.0 * B.T @ P).ravel(), rtol=1e-9)
    np.testing.assert_allclose(conditional_output(A, B, model.K), model.h, rtol=1e-12)
    assert LYAPUNOV_Q == 0.0206


def test_manifold_weight_of_the_conditional_output_is_small(model):
    # Spec section 4: the weight on the equilibrium-manifold direction (1, 0, -1, 0).
    assert model.h[0] - model.h[2] == pytest.approx(-0.019, abs=0.001)


@pytest.mark.parametrize('q1_deg', [45.0, 60.0, 90.0, 120.0])
def test_gains_designed_elsewhere_on_the_manifold_place_the_same_poles(q1_deg):
    q1 = math.radians(q1_deg)
    g = gains_for('model', q1)
    assert g.q_ref == pytest.approx((q1, math.pi / 2 - q1))
    assert g.u_e == pytest.approx(0.2087 * 9.81 * math.cos(q1))
    A, B = linearised_at(q1)
    eig = np.linalg.eigvals(A - B @ g.K.reshape(1, 4))
    np.testing.assert_allclose(sorted_poles(eig), sorted_poles(LINEAR_POLES), rtol=1e-6)
    Aa, Ba = augmented(A, B)
    eig = np.linalg.eigvals(Aa - Ba @ g.K_a.reshape(1, 5))
    np.testing.assert_allclose(sorted_poles(eig), sorted_poles(INTEGRAL_POLES), rtol=1e-6)


UNCONTROLLABLE_NOTE = (
    'With link 1 horizontal and link 2 upright, dg/dq = -th5 g0 [[1, 1], [1, 1]] has rank one'
    ' and the linearisation is uncontrollable.')


def test_uncontrollable_target_at_0_degrees_is_refused():
    # See UNCONTROLLABLE_NOTE. At q1 = 0, sin q1 is exactly 0 and so is the test's margin.
    with pytest.raises(ValueError, match='not controllable'):
        design_gains(0.0)


def test_uncontrollable_target_at_180_degrees_is_refused():
    # See UNCONTROLLABLE_NOTE, mirrored: link 1 points the other way along the horizontal.
    A, B = linearised_at(math.pi)
    ctrb = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(4)])
    assert np.linalg.matrix_rank(ctrb, tol=1e-6 * np.linalg.norm(ctrb, 2)) < 4
    with pytest.raises(ValueError, match='not controllable'):
        design_gains(math.pi)


def test_link_1_vertical_with_link_2_straight_is_controllable():
    # q1 = 90 deg, q2 = 0: not one of the uncontrollable points.
    A, B = linearised_at(math.pi / 2)
    ctrb = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 4
    assert np.abs(design_gains(math.pi / 2).K).max() < 100


def test_thesis_gains_exist_only_at_75_degrees():
    assert gains_for('thesis', TARGET_Q1).source == 'thesis'
    with pytest.raises(ValueError):
        gains_for('thesis', math.radians(60.0))


def test_unknown_gain_source_is_refused():
    with pytest.raises(ValueError):
        gains_for('manufacturer', TARGET_Q1)
