"""The nominal Pendubot model against the spec's equations, Appendix A and physics."""

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pendubot_model.model import (
    NOMINAL,
    PendubotParams,
    accelerations,
    accelerations_of,
    dynamics_terms,
    energy,
    linearise,
    link2_pendulum,
    link2_tilt,
    rk4_step,
    rk4_stepper,
    upright_equilibrium,
    upright_error,
    wrap_angle,
)
from pendubot_sim.plant import Plant, rk4_substeps

TARGET_Q1 = math.radians(75.0)
HANGING_STATE = np.array([-math.pi / 2, 0.0, 0.0, 0.0])

# Appendix A's linearisation at q1 = 75 deg, q2 = 15 deg (docs/design.md): entries
# A[1, 0], A[1, 2], A[3, 0], A[3, 2] and B[1], B[3]; all others are 0 or 1.
THESIS_A = {(1, 0): 63.29, (1, 2): -23.82, (3, 0): -60.39, (3, 2): 102.91}
THESIS_B = {1: 44.07, 3: -82.63}


def spec_accelerations(x, tau, p=NOMINAL):
    """qddot = D^-1 ([tau, 0] - C qdot - g), with D, C, g written out as in the spec."""
    q1, w1, q2, w2 = x
    c2, s2 = math.cos(q2), math.sin(q2)
    D = np.array([[p.th1 + p.th2 + 2 * p.th3 * c2, p.th2 + p.th3 * c2],
                  [p.th2 + p.th3 * c2, p.th2]])
    C = np.array([[-p.th3 * s2 * w2, -p.th3 * s2 * (w1 + w2)],
                  [p.th3 * s2 * w1, 0.0]])
    g = np.array([p.th4 * p.g0 * math.cos(q1) + p.th5 * p.g0 * math.cos(q1 + q2),
                  p.th5 * p.g0 * math.cos(q1 + q2)])
    return np.linalg.solve(D, np.array([tau, 0.0]) - C @ np.array([w1, w2]) - g)


def analytic_linearisation(q1, p=NOMINAL):
    """(A, B) at the upright equilibrium with link 1 at q1, in closed form.

    f(x, tau) = D(q)^-1 (tau e1 - C(q, qdot) qdot - g(q)). At an equilibrium qdot = 0 and
    tau e1 = g(q), so the derivative of D^-1 multiplies a zero residual, and C qdot is
    quadratic in qdot; what is left is
        d qddot / dq    = -D^-1 dg/dq,
        d qddot / dqdot = 0,
        d qddot / dtau  = D^-1 e1,
    with dg1/dq1 = -th4 g0 sin q1 - th5 g0 sin(q1 + q2) and every other entry of dg/dq
    equal to -th5 g0 sin(q1 + q2).
    """
    q2 = math.pi / 2 - q1
    c2 = math.cos(q2)
    d11 = p.th1 + p.th2 + 2 * p.th3 * c2
    d12 = p.th2 + p.th3 * c2
    d22 = p.th2
    det = d11 * d22 - d12 * d12
    inv = [[d22 / det, -d12 / det], [-d12 / det, d11 / det]]
    s12 = p.th5 * p.g0 * math.sin(q1 + q2)
    dg = [[-p.th4 * p.g0 * math.sin(q1) - s12, -s12], [-s12, -s12]]
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    for row, i in ((1, 0), (3, 1)):
        for col, j in ((0, 0), (2, 1)):
            A[row, col] = -(inv[i][0] * dg[0][j] + inv[i][1] * dg[1][j])
    B = np.array([0.0, inv[0][0], 0.0, inv[1][0]])
    return A, B


def model_linearisation(q1=TARGET_Q1, p=NOMINAL):
    eq = upright_equilibrium(q1, p)
    return linearise(eq.x, eq.voltage, p)


# ------------------------------------------------------------------ equations of motion
@settings(max_examples=300, deadline=None)
@given(st.floats(-7, 7), st.floats(-20, 20), st.floats(-7, 7), st.floats(-20, 20),
       st.floats(-10, 10))
def test_accelerations_follow_the_spec_equations_of_motion(q1, w1, q2, w2, tau):
    got = accelerations(q1, w1, q2, w2, tau)
    want = spec_accelerations((q1, w1, q2, w2), tau)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-math.pi, math.pi))
def test_every_upright_equilibrium_is_at_rest_under_its_holding_voltage(q1):
    eq = upright_equilibrium(q1)
    assert eq.q1 + eq.q2 == pytest.approx(math.pi / 2)
    assert eq.voltage == pytest.approx(NOMINAL.th4 * NOMINAL.g0 * math.cos(q1))
    np.testing.assert_allclose(accelerations(eq.q1, 0.0, eq.q2, 0.0, eq.voltage), 0.0,
                               atol=1e-10)


def test_thesis_equilibrium_and_holding_voltage():
    eq = upright_equilibrium(TARGET_Q1)
    assert math.degrees(eq.q2) == pytest.approx(15.0)
    # Spec: u_e = th4 g0 cos(75 deg) = 0.5299 V (the thesis prints 0.5296).
    assert eq.voltage == pytest.approx(0.5299, abs=5e-5)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e3, 1e3) | st.sampled_from([-math.pi, math.pi, -math.pi - 1e-16,
                                               math.nextafter(-math.pi, -4.0)]))
def test_wrap_angle_lands_in_minus_pi_to_pi_and_keeps_the_direction(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped < math.pi
    turns = (angle - wrapped) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)


# ------------------------------------------------------------------------ linearisation
def test_analytic_linearisation_agrees_with_model_central_differences():
    A_model, B_model = model_linearisation()
    A_exact, B_exact = analytic_linearisation(TARGET_Q1)
    np.testing.assert_allclose(A_model, A_exact, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B_model, B_exact, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize('q1_deg', [45.0, 60.0, 80.0, 100.0])
def test_analytic_linearisation_agrees_elsewhere_on_the_manifold(q1_deg):
    A_model, B_model = model_linearisation(math.radians(q1_deg))
    A_exact, B_exact = analytic_linearisation(math.radians(q1_deg))
    np.testing.assert_allclose(A_model, A_exact, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B_model, B_exact, rtol=1e-6, atol=1e-6)


def test_linearisation_matches_our_printed_values():
    # docs/design.md: A = [[0,1,0,0],[63.11,0,-23.41,0],[0,0,0,1],[-59.45,0,101.98,0]],
    # B = [0, 43.75, 0, -81.63].
    for A, B in (model_linearisation(), analytic_linearisation(TARGET_Q1)):
        np.testing.assert_allclose(A, [[0, 1, 0, 0], [63.11, 0, -23.41, 0], [0, 0, 0, 1],
                                       [-59.45, 0, 101.98, 0]], atol=0.006)
        np.testing.assert_allclose(B, [0, 43.75, 0, -81.63], atol=0.006)


# Relative difference from Appendix A, entry by entry, of the linearisation of the
# spec's model (g0 = 9.81): A21 -0.28 %, A23 -1.73 %, A41 -1.56 %, A43 -0.91 %,
# B2 -0.72 %, B4 -1.21 %. Two entries sit just above 1.5 %: the thesis took its matrices
# from the manufacturer's code, whose constants differ slightly from the identified th's
# (g0 = 9.8 makes A23 and A41 worse, not better).
APPENDIX_A_TOLERANCE = {(1, 0): 0.015, (1, 2): 0.018, (3, 0): 0.018, (3, 2): 0.015}


@pytest.mark.parametrize('entry', sorted(THESIS_A))
def test_linearisation_a_matches_appendix_a(entry):
    for A, _ in (model_linearisation(), analytic_linearisation(TARGET_Q1)):
        assert A[entry] == pytest.approx(THESIS_A[entry], rel=APPENDIX_A_TOLERANCE[entry])


@pytest.mark.parametrize('entry', sorted(THESIS_B))
def test_linearisation_b_matches_appendix_a_within_1_5_percent(entry):
    for _, B in (model_linearisation(), analytic_linearisation(TARGET_Q1)):
        assert B[entry] == pytest.approx(THESIS_B[entry], rel=0.015)


def test_structural_zeros_and_ones_of_the_linearisation():
    A, B = model_linearisation()
    mask = np.ones((4, 4), dtype=bool)
    for entry in THESIS_A:
        mask[entry] = False
    np.testing.assert_allclose(A[mask], np.eye(4, k=1)[mask], atol=1e-6)
    assert B[0] == pytest.approx(0.0, abs=1e-6) and B[2] == pytest.approx(0.0, abs=1e-6)


def test_th2_0_0106_reproduces_appendix_b_and_the_ocr_0_016_does_not():
    thesis = np.array([THESIS_B[1], THESIS_B[3]])
    _, B_good = model_linearisation(p=NOMINAL)
    _, B_ocr = model_linearisation(p=NOMINAL.with_changes(th2=0.016))
    good = np.abs(B_good[[1, 3]] / thesis - 1.0)
    ocr = np.abs(B_ocr[[1, 3]] / thesis - 1.0)
    assert NOMINAL.th2 == 0.0106
    assert good.max() < 0.015
    assert ocr.min() > 0.1  # B2 is 11 % off, B4 25 %


# ------------------------------------------------------------------------------- energy
SWINGING_STATES = [(-math.pi / 2 + 1.2, 0.0, 0.8, 0.0), (0.93, 0.0, 1.5, 3.0),
                   (0.3, 2.0, -1.0, 4.0)]


def energy_scale(x0):
    """|E(x0) - E(hanging at rest)|: the energy the swing carries [V rad]."""
    return abs(energy(np.array(x0)) - energy(HANGING_STATE))


@pytest.mark.parametrize('x0', SWINGING_STATES)
def test_energy_is_conserved_without_input_or_friction(x0):
    plant = Plant(x0=x0)
    e0, scale = energy(np.array(x0)), energy_scale(x0)
    drift, speed = 0.0, 0.0
    for _ in range(5000):  # 10 s at 500 Hz
        plant.step(0.0, 0.002)
        drift = max(drift, abs(energy(plant.state()) - e0))
        speed = max(speed, abs(plant.x[1]), abs(plant.x[3]))
    assert speed > 5.0  # the arm really swings
    assert drift / scale < 1e-6


def test_energy_gained_equals_work_of_a_constant_voltage():
    # With tau held, dE/dt = tau q1dot, so E(T) - E(0) = tau (q1(T) - q1(0)).
    x0, tau = SWINGING_STATES[0], 0.8
    plant = Plant(x0=x0)
    for _ in range(1000):
        plant.step(tau, 0.002)
    gained = energy(plant.state()) - energy(np.array(x0))
    work = tau * (plant.x[0] - x0[0])
    assert abs(work) > 0.1
    assert abs(gained - work) / energy_scale(x0) < 1e-6


def test_energy_scale_is_zero_at_the_horizontal():
    assert energy(np.zeros(4)) == 0.0
    assert energy(HANGING_STATE) == pytest.approx(-NOMINAL.g0 * (NOMINAL.th4 + NOMINAL.th5))


@pytest.mark.parametrize('viscous, coulomb', [((0.005, 0.0005), (0.0, 0.0)),
                                              ((0.0, 0.0), (0.02, 0.002)),
                                              ((0.005, 0.0005), (0.02, 0.002))])
def test_friction_dissipates_energy(viscous, coulomb):
    x0 = SWINGING_STATES[0]
    params = NOMINAL.with_changes(viscous=viscous, coulomb=coulomb)
    plant = Plant(params, x0=x0)
    scale = energy_scale(x0)
    energies = [energy(np.array(x0), params)]
    for _ in range(5000):
        plant.step(0.0, 0.002)
        energies.append(energy(plant.state(), params))
    energies = np.array(energies)
    assert np.diff(energies).max() < 1e-6 * scale  # never gains energy
    assert energies[0] - energies[-1] > 0.2 * scale


def test_friction_defaults_to_zero():
    assert NOMINAL.viscous == (0.0, 0.0) and NOMINAL.coulomb == (0.0, 0.0)


# -------------------------------------------------------------------------------- plant
def test_rk4_substeps_are_at_most_a_millisecond():
    for dt, n in ((0.001, 1), (0.002, 2), (0.005, 5), (0.0025, 3), (0.0001, 1)):
        assert rk4_substeps(dt) == n
        assert dt / n <= 1e-3 + 1e-15


def test_plant_saturates_the_amplifier_and_reports_the_applied_voltage():
    plant = Plant()
    assert plant.step(25.0, 0.002) == NOMINAL.voltage_limit
    assert plant.step(-25.0, 0.002) == -NOMINAL.voltage_limit
    assert plant.step(1.25, 0.002) == 1.25


def test_plant_starts_hanging_at_rest_and_stays_there_without_input():
    plant = Plant()
    np.testing.assert_array_equal(plant.state(), HANGING_STATE)
    for _ in range(500):
        plant.step(0.0, 0.002)
    np.testing.assert_allclose(plant.state(), HANGING_STATE, atol=1e-12)


@pytest.mark.parametrize('command', [math.nan, math.inf, -math.inf])
def test_plant_step_refuses_non_finite_voltage_and_keeps_its_state(command):
    plant = Plant(x0=SWINGING_STATES[1])
    plant.step(0.5, 0.002)
    before = plant.state()
    with pytest.raises(ValueError):
        plant.step(command, 0.002)
    np.testing.assert_array_equal(plant.state(), before)


def test_plant_refuses_non_finite_state_and_hidden_torque():
    plant = Plant()
    with pytest.raises(ValueError):
        plant.reset((0.0, math.nan, 0.0, 0.0))
    with pytest.raises(ValueError):
        plant.reset((0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        plant.set_hidden_torque(math.inf)
    np.testing.assert_array_equal(plant.state(), HANGING_STATE)
    assert plant.hidden_torque == 0.0


def test_plant_steps_as_rk4_step_and_new_params_act_from_the_next_step():
    # The plant's bound integrator against the reference, with the step length changing
    # and the parameters replaced mid-run (as the sim's voltage_limit parameter does).
    plant, x = Plant(x0=SWINGING_STATES[1]), SWINGING_STATES[1]
    p = NOMINAL
    for k, (command, dt) in enumerate([(3.0, 0.002), (12.0, 0.002), (-4.0, 0.001),
                                       (5.0, 0.004), (8.0, 0.002), (-9.0, 0.002)]):
        if k == 4:
            p = NOMINAL.with_changes(voltage_limit=6.0, th1=0.031)
            plant.params = p
        applied = plant.step(command, dt)
        assert applied == min(max(command, -p.voltage_limit), p.voltage_limit)
        x = rk4_step(x, applied, dt, p, rk4_substeps(dt))
        assert bits(plant.x) == bits(x)


# ------------------------------------------------------------------------- parameters
POSITIVE_FIELDS = ('th1', 'th2', 'th3', 'th4', 'th5', 'g0', 'voltage_limit')


@pytest.mark.parametrize('name', POSITIVE_FIELDS)
@pytest.mark.parametrize('value', [0.0, -0.01, math.nan, math.inf, -math.inf])
def test_params_refuse_non_positive_or_non_finite_values(name, value):
    with pytest.raises(ValueError):
        PendubotParams(**{name: value})
    with pytest.raises(ValueError):
        NOMINAL.with_changes(**{name: value})


@pytest.mark.parametrize('name', ['viscous', 'coulomb'])
@pytest.mark.parametrize('value', [(-0.1, 0.0), (0.0, math.nan), (math.inf, 0.0), (0.1,),
                                   (0.1, 0.1, 0.1)])
def test_params_refuse_bad_friction(name, value):
    with pytest.raises(ValueError):
        PendubotParams(**{name: value})


def test_params_refuse_an_inertia_that_is_not_positive_definite():
    # det D = th1 th2 - th3^2 cos^2 q2 must stay positive for every q2.
    with pytest.raises(ValueError):
        PendubotParams(th3=math.sqrt(NOMINAL.th1 * NOMINAL.th2) * 1.01)


def test_nominal_parameters_are_the_spec_ones():
    p = NOMINAL
    assert (p.th1, p.th2, p.th3, p.th4, p.th5, p.g0) == (0.0308, 0.0106, 0.0095, 0.2087,
                                                        0.0630, 9.81)
    assert p.voltage_limit == 10.0


@pytest.mark.parametrize('q1, q2', [(-math.pi / 2, 0.0), (math.pi / 2, 0.0), (1.2, 0.37),
                                    (0.3, -2.9), (-4.0, 7.5), (math.pi / 2, 2 * math.pi)])
def test_link2_tilt_is_the_angle_of_link_2_from_upright_in_the_plane(q1, q2):
    # link 2 as a vector in the plane, from the elbow to its end
    dx, dy = math.cos(q1 + q2), math.sin(q1 + q2)
    from_upright = math.atan2(-dx, dy)  # angle of (dx, dy) measured from (0, 1)
    assert link2_tilt(q1, q2) == pytest.approx(from_upright, abs=1e-12) or \
        abs(from_upright) == pytest.approx(math.pi)
    assert upright_error(q1, q2) == pytest.approx(abs(from_upright), abs=1e-12)


def test_link2_pendulum_is_link_2s_small_swing_frequency_squared_with_link_1_held():
    # link 1 held hanging: th2 q2'' = -th5 g0 cos(q1 + q2) = -th5 g0 sin(q2) ~ -a th2 q2
    q2 = 1e-6
    d11, d12, d22, h1, h2, g1, g12 = dynamics_terms(-math.pi / 2, 0.0, q2, 0.0)
    assert -(h2 + g12) / d22 / q2 == pytest.approx(-link2_pendulum(), rel=1e-9)


# ------------------------------------------------------------- the per-sample kernels
def bits(values: tuple[float, ...]) -> bytes:
    """The IEEE doubles' bytes: equal only for the same bits (signed zeros, nan)."""
    return struct.pack(f'<{len(values)}d', *values)


RIGS = {'nominal': NOMINAL,
        'scaled': NOMINAL.scaled((1.1, 0.9, 1.05, 0.95, 1.02)).with_changes(voltage_limit=5.0),
        'viscous': NOMINAL.with_changes(viscous=(0.02, 0.001)),
        'coulomb': NOMINAL.with_changes(coulomb=(0.1, 0.0), viscous=(0.0, 0.003))}


@pytest.mark.parametrize('rig', sorted(RIGS))
@settings(max_examples=300, deadline=None)
@given(st.floats(-50, 50), st.floats(-60, 60), st.floats(-50, 50), st.floats(-60, 60),
       st.floats(-12, 12))
def test_the_bound_kernels_give_the_bits_of_the_reference_functions(rig, q1, w1, q2, w2,
                                                                    tau):
    p = RIGS[rig]
    assert bits(accelerations_of(p)(q1, w1, q2, w2, tau)) == bits(
        accelerations(q1, w1, q2, w2, tau, p))
    for dt, substeps in ((0.002, 2), (0.001, 1), (0.004, 4), (0.0005, 1), (0.003, 3)):
        assert bits(rk4_stepper(p, dt, substeps)(q1, w1, q2, w2, tau)) == bits(rk4_step(
            (q1, w1, q2, w2), tau, dt, p, substeps))
