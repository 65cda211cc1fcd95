"""High-gain observer: convergence, accuracy at the lab's rates, quantisation, the applied
voltage, its exact discretisation and its refusal of bad input."""

import math

import numpy as np
import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_model.model import NOMINAL, mass_matrix, upright_equilibrium
from pendubot_observer.high_gain_observer import (
    DEFAULT_ALPHA,
    DEFAULT_EPSILON,
    HighGainObserver,
    observer_coefficients,
)

from testkit.core import BALANCE, TARGET_Q1, lab_run

EPS = DEFAULT_EPSILON
RATES = (200.0, 500.0, 1000.0)


@pytest.fixture(scope='module')
def unquantised_runs():
    """Swing-up and balance with exact angles and the observer in the loop, per rate."""
    settings = SupervisorSettings(integrator_mode='conditional', disturbance_voltage=-1.6)
    return {rate: simulate(LoopConfig(duration=3.0, rate_hz=rate, supervisor=settings,
                                      counts_per_rev=None))
            for rate in RATES}


def replay(trajectory, observer, start):
    """Feed the observer samples start+1.. of a run; return the estimates (N - start - 1, 4)."""
    out = []
    for k in range(start + 1, len(trajectory.t)):
        out.append(observer.update(trajectory.t[k], trajectory.y[k], trajectory.applied[k - 1]))
    return np.array(out)


# ---------------------------------------------------------------------------- accuracy
def test_unquantised_runs_are_realistic(unquantised_runs):
    for trajectory in unquantised_runs.values():
        assert trajectory.catch_time() is not None
        speed = np.abs(trajectory.x[:, [1, 3]]).max()
        assert 5.0 < speed < 30.0  # a swing-up, not a frictionless arm pumped to 100 rad/s


@pytest.mark.parametrize('rate', RATES)
@pytest.mark.parametrize('start_time', [0.2, 0.4, 1.5])  # fast swing-up, mid-air, balance
def test_wrong_initial_velocity_estimate_converges_within_0_1_s(unquantised_runs, rate,
                                                                start_time):
    trajectory = unquantised_runs[rate]
    k0 = int(round(start_time * rate))
    observer = HighGainObserver()
    wrong = (trajectory.x[k0, 1] + 5.0, trajectory.x[k0, 3] - 5.0)
    observer.reset(trajectory.t[k0], trajectory.y[k0], velocity=wrong)
    estimates = replay(trajectory, observer, k0)
    t = trajectory.t[k0 + 1:] - trajectory.t[k0]
    error = np.abs(estimates[:, [1, 3]] - trajectory.x[k0 + 1:, [1, 3]]).max(axis=1)
    first_below = t[np.argmax(error < 0.05)]
    print(f'{rate:.0f} Hz, restart at {start_time} s: error below 0.05 rad/s after '
          f'{first_below * 1e3:.0f} ms')
    after = t >= 0.1
    assert error[after].max() < 0.05


@pytest.mark.parametrize('rate', RATES)
def test_velocity_estimate_is_accurate_at_200_500_and_1000_hz(unquantised_runs, rate):
    trajectory = unquantised_runs[rate]
    after = trajectory.t >= 0.1
    error = np.abs(trajectory.xhat[after] - trajectory.x[after])
    print(f'{rate:.0f} Hz: worst velocity error {error[:, [1, 3]].max():.4f} rad/s, '
          f'worst angle error {error[:, [0, 2]].max():.2e} rad')
    assert error[:, [1, 3]].max() < 0.05
    assert error[:, [0, 2]].max() < 1e-3


def test_finer_sampling_is_more_accurate(unquantised_runs):
    worst = []
    for rate in RATES:
        trajectory = unquantised_runs[rate]
        after = trajectory.t >= 0.1
        worst.append(np.abs(trajectory.xhat[after][:, [1, 3]]
                            - trajectory.x[after][:, [1, 3]]).max())
    assert worst[0] > worst[1] > worst[2]


@pytest.mark.slow
@pytest.mark.graph
def test_velocity_rms_error_under_1250_count_quantisation():
    trajectory = lab_run('conditional', 0.25)
    balance = trajectory.phase == BALANCE
    error = trajectory.xhat[balance] - trajectory.x[balance]
    rms = np.sqrt(np.mean(error[:, [1, 3]] ** 2, axis=0))
    rms_angle = np.sqrt(np.mean(error[:, [0, 2]] ** 2, axis=0))
    # What differencing the encoder readings would give, for comparison.
    difference = np.diff(trajectory.y, axis=0) / (trajectory.t[1] - trajectory.t[0])
    naive = difference[balance[1:]] - trajectory.x[1:][balance[1:]][:, [1, 3]]
    rms_naive = np.sqrt(np.mean(naive ** 2, axis=0))
    print(f'balance, 1250 counts, eps 8 ms, 500 Hz: velocity RMS error q1dot {rms[0]:.4f}, '
          f'q2dot {rms[1]:.4f} rad/s (backward difference {rms_naive[0]:.3f}, '
          f'{rms_naive[1]:.3f}); angle RMS error {rms_angle[0]:.2e}, {rms_angle[1]:.2e} rad')
    assert np.all(rms < 0.1)
    assert np.all(rms < rms_naive / 4)
    assert np.all(rms_angle < 0.5 * 2 * math.pi / 1250)


# -------------------------------------------------------------- the applied voltage
@pytest.fixture(scope='module')
def disturbance_seen_and_hidden():
    """Balance from the upright equilibrium, exact angles, with -1.6 V either added to the
    command (the observer sees it) or applied at the motor unknown to the observer."""
    x0 = tuple(upright_equilibrium(TARGET_Q1).x)
    runs = {}
    for mode in ('none', 'conditional'):
        for hidden in (False, True):
            settings = SupervisorSettings(integrator_mode=mode,
                                          disturbance_voltage=0.0 if hidden else -1.6)
            runs[mode, hidden] = simulate(LoopConfig(
                duration=20.0, supervisor=settings, x0=x0, counts_per_rev=None,
                hidden_torque=-1.6 if hidden else 0.0))
    return runs


def test_observer_uses_the_applied_voltage(disturbance_seen_and_hidden):
    seen = disturbance_seen_and_hidden['none', False]
    last = seen.t > 15.0
    bias = (seen.xhat - seen.x)[last][:, [1, 3]].mean(axis=0)
    assert np.all(seen.phase == BALANCE)
    assert np.abs(bias).max() < 0.01


def test_hiding_the_disturbance_biases_the_velocity_by_two_eps_a_err(
        disturbance_seen_and_hidden):
    hidden = disturbance_seen_and_hidden['none', True]
    last = hidden.t > 15.0
    assert np.all(hidden.phase == BALANCE)
    bias = (hidden.xhat - hidden.x)[last][:, [1, 3]].mean(axis=0)
    # True minus model acceleration from the hidden torque d: a_err = D^-1(q) [d, 0];
    # the error dynamics of the observer settle at qdot - qdot_hat = 2 eps a_err.
    a_err = np.array([np.linalg.solve(mass_matrix(x[0], x[2]), [-1.6, 0.0])
                      for x in hidden.x[last]])
    predicted = (-2.0 * EPS * a_err).mean(axis=0)
    print(f'hidden -1.6 V: velocity bias {bias.round(3)} rad/s, 2 eps a_err predicts '
          f'{predicted.round(3)}')
    np.testing.assert_allclose(bias, predicted, rtol=0.1)
    assert np.abs(bias).min() > 0.8  # about 1 rad/s (docs/design.md)


def test_hidden_disturbance_leaves_the_conditional_integrator_a_large_offset(
        disturbance_seen_and_hidden):
    offsets = {}
    for hidden in (False, True):
        run = disturbance_seen_and_hidden['conditional', hidden]
        offsets[hidden] = abs(run.x[run.t > 15.0, 0].mean() - TARGET_Q1)
    print(f'conditional mu 0.25, q1 offset 15-20 s: seen {offsets[False]:.3f} rad, '
          f'hidden {offsets[True]:.3f} rad')
    assert offsets[True] > 0.8
    assert offsets[True] > 4 * offsets[False]


# --------------------------------------------------------------------- discretisation
def rk4_linear_part(dt, eps, alpha, z0, steps=2000):
    """Integrate one joint's observer over dt with y(t) = y_s + slope t and phi0 held.

    z0 = (qhat, qdot_hat, y_s, slope, phi0); returns (qhat, qdot_hat) at dt.
    """
    a1, a2 = alpha
    qhat, qdot, y_s, slope, phi0 = z0

    def f(t, q, w):
        innovation = y_s + slope * t - q
        return w + a1 / eps * innovation, phi0 + a2 / eps ** 2 * innovation

    h = dt / steps
    t = 0.0
    for _ in range(steps):
        k1 = f(t, qhat, qdot)
        k2 = f(t + h / 2, qhat + h / 2 * k1[0], qdot + h / 2 * k1[1])
        k3 = f(t + h / 2, qhat + h / 2 * k2[0], qdot + h / 2 * k2[1])
        k4 = f(t + h, qhat + h * k3[0], qdot + h * k3[1])
        qhat += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qdot += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        t += h
    return qhat, qdot


@pytest.mark.parametrize('dt', [0.001, 0.002, 0.005])
@pytest.mark.parametrize('eps, alpha', [(0.008, DEFAULT_ALPHA), (0.002, DEFAULT_ALPHA),
                                        (0.008, (3.0, 2.0))])
def test_observer_coefficients_equal_a_fine_rk4_integration(dt, eps, alpha):
    coefficients = observer_coefficients(dt, eps, alpha)
    assert coefficients.shape == (2, 5)
    for j in range(5):
        z0 = np.zeros(5)
        z0[j] = 1.0
        np.testing.assert_allclose(coefficients[:, j], rk4_linear_part(dt, eps, alpha, z0),
                                   rtol=1e-9, atol=1e-12)


def test_coefficients_track_a_ramp_exactly_when_the_model_is_right():
    # y = y0 + v t with phi0 = 0 is a trajectory of the observer started on it.
    c = observer_coefficients(0.002, EPS)
    y0, v = 0.4, 3.0
    new = c @ np.array([y0, v, y0, v, 0.0])
    np.testing.assert_allclose(new, [y0 + v * 0.002, v], atol=1e-12)


def test_default_observer_has_a_double_pole_at_minus_one_over_eps():
    a1, a2 = DEFAULT_ALPHA
    poles = np.roots([1.0, a1 / EPS, a2 / EPS ** 2])
    np.testing.assert_allclose(poles, [-1 / EPS, -1 / EPS], rtol=1e-6)
    assert EPS == 0.008


# ---------------------------------------------------------------------------- bad input
def started_observer():
    observer = HighGainObserver()
    t, y = 0.0, (-math.pi / 2, 0.0)
    for k in range(1, 20):
        t = k * 0.002
        y = (-math.pi / 2 + 0.01 * k, 0.005 * k)
        observer.update(t, y, 0.3)
    return observer, t


def observer_state(observer):
    return observer.estimate, observer._last_t, observer._last_y


@pytest.mark.parametrize('bad', [
    {'t': math.nan}, {'t': math.inf}, {'y': (math.nan, 0.0)}, {'y': (0.0, -math.inf)},
    {'voltage': math.nan}, {'voltage': math.inf},
])
def test_non_finite_input_raises_and_leaves_the_estimate_unchanged(bad):
    observer, t = started_observer()
    reference, _ = started_observer()
    before = observer_state(observer)
    args = {'t': t + 0.002, 'y': (-1.3, 0.1), 'voltage': 0.3} | bad
    with pytest.raises(ValueError):
        observer.update(**args)
    assert observer_state(observer) == before
    # The next good sample gives what it would have given without the bad one.
    np.testing.assert_array_equal(observer.update(t + 0.002, (-1.3, 0.1), 0.3),
                                  reference.update(t + 0.002, (-1.3, 0.1), 0.3))


def test_time_going_backwards_is_refused_and_changes_nothing():
    observer, t = started_observer()
    before = observer_state(observer)
    with pytest.raises(ValueError):
        observer.update(t - 0.002, (-1.3, 0.1), 0.3)
    assert observer_state(observer) == before


def test_first_sample_starts_at_the_measurement_at_rest():
    observer = HighGainObserver()
    np.testing.assert_array_equal(observer.update(0.0, (0.2, -0.1), 1.0), [0.2, 0.0, -0.1, 0.0])


def test_repeated_sample_time_changes_nothing():
    observer, t = started_observer()
    before = observer_state(observer)
    np.testing.assert_array_equal(observer.update(t, (5.0, 5.0), 9.0), before[0])
    assert observer_state(observer) == before


def test_a_long_gap_restarts_at_the_measurement():
    observer, t = started_observer()
    estimate = observer.update(t + 0.5, (0.3, 0.2), 0.0)
    np.testing.assert_array_equal(estimate, [0.3, 0.0, 0.2, 0.0])


@pytest.mark.parametrize('eps', [0.0, -0.008, math.nan, math.inf])
def test_bad_epsilon_is_refused_and_changes_nothing(eps):
    observer = HighGainObserver(epsilon=0.01)
    with pytest.raises(ValueError):
        observer.set_epsilon(eps)
    assert observer.epsilon == 0.01
    with pytest.raises(ValueError):
        HighGainObserver(epsilon=eps)


# ----------------------------------------------------------------------- per-sample path
def test_step_is_update_as_a_tuple(unquantised_runs):
    trajectory = unquantised_runs[500.0]
    stepped, updated = HighGainObserver(), HighGainObserver()
    for k in range(1, len(trajectory.t)):
        args = (float(trajectory.t[k]), tuple(trajectory.y[k].tolist()),
                float(trajectory.applied[k - 1]))
        estimate = stepped.step(*args)
        assert type(estimate) is tuple and all(type(v) is float for v in estimate)
        np.testing.assert_array_equal(updated.update(*args), estimate)


def test_irregular_intervals_take_the_map_of_their_rounded_interval():
    # Stamps a few ulps apart share one map (the one made for the first of them); more
    # distinct rounded intervals than are kept start the cache afresh.
    observer = HighGainObserver()
    t = 0.0
    observer.step(t, (0.1, 0.2), 0.0)
    dts = [0.002, 0.002 + 2e-18, 0.002 - 4e-18] + [0.001 + k * 1e-6 for k in range(70)]
    for dt in dts:
        t += dt
        observer.step(t, (0.1, 0.2), 0.0)
        key = round(dt, 12)
        assert observer._map(dt) == observer._coefficients[key]
        want = tuple(observer_coefficients(dt, EPS).ravel().tolist())
        assert max(abs(a - b) for a, b in zip(observer._map(dt), want, strict=True)) < 1e-12
    assert len(observer._coefficients) <= 64


def test_replacing_the_model_takes_effect_at_the_next_sample():
    other = NOMINAL.scaled((1.1, 1.0, 0.9, 1.0, 1.05))
    observer = HighGainObserver()
    for k in range(5):
        observer.step(k * 0.002, (0.1 + 0.01 * k, 0.2), 1.0)
    fresh = HighGainObserver(other)
    fresh.reset(observer._last_t, observer._last_y)
    fresh.estimate = observer.estimate
    observer.params = other
    assert observer.step(0.01, (0.16, 0.21), 1.0) == fresh.step(0.01, (0.16, 0.21), 1.0)
