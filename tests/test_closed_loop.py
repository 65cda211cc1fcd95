"""The in-process closed loop: the thesis experiment (docs/design.md) as the emulator runs it.

500 Hz, 1250-count encoders, observer eps = 8 ms, d = -1.6 V added to the balance law's
output, swing-up from hanging. The 60 s runs are shared with the other test modules
through `core_helpers.lab_run`.
"""

import json
import math

import numpy as np
import pytest

from pendubot_controller.gains import thesis_gains
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.bench import inprocess as bench
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_model.model import NOMINAL
from pendubot_model.run_defaults import sample_period_ns

from testkit.core import (
    BALANCE,
    TARGET_Q1,
    THESIS_DISTURBANCE,
    decay_time_constant,
    lab_ensemble,
    lab_run,
    moving_mean,
    none_mode_offset,
)

RESOLUTION = 2 * math.pi / 1250
MODES = [('none', 0.25), ('integral', 0.25), ('conditional', 0.25), ('conditional', 0.15)]


def q1_error(trajectory):
    return trajectory.x[:, 0] - TARGET_Q1


def offset_decay(trajectory):
    """Decay time constant [s] of the q1 offset over the first 30 s of balance.

    Log-linear fit of the 1 s moving mean of |q1 - 75 deg| from 1 s to 30 s after the catch,
    where it is above 0.1 rad: twice the floor that quantised sensing leaves for mu = 0.15,
    so the floor does not pass for a slower decay.
    """
    catch = trajectory.catch_time()
    t, mean = moving_mean(trajectory.t, np.abs(q1_error(trajectory)))
    window = (t >= catch + 1.0) & (t <= catch + 30.0) & (mean > 0.1)
    return decay_time_constant(t[window], mean[window])


# ---------------------------------------------------------------------- swing-up, catch
def late_mean_error(trajectory) -> float:
    """Mean of the 1 s moving mean of |q1 - 75 deg| over 55-60 s [rad]."""
    t, mean_abs = moving_mean(trajectory.t, np.abs(q1_error(trajectory)))
    return float(mean_abs[t > 55.0].mean())


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('mode, mu', MODES)
def test_each_mode_swings_up_and_catches_within_5_s(mode, mu):
    catches = []
    for trajectory in lab_ensemble(mode, mu):  # every run of the ensemble
        catch = trajectory.catch_time()
        assert catch is not None and catch < 5.0
        after = trajectory.t >= catch
        assert np.all(trajectory.phase[after] == BALANCE)  # and never falls in 60 s
        upright = trajectory.x[after, 0] + trajectory.x[after, 2] - math.pi / 2
        assert np.abs(upright[trajectory.t[after] > catch + 2.0]).max() < 0.05
        catches.append(catch)
    print(f'{mode} mu {mu}: caught at {min(catches):.3f}-{max(catches):.3f} s')


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('mode, mu', MODES)
def test_balance_voltage_stays_inside_the_amplifier_limit(mode, mu):
    trajectory = lab_run(mode, mu)
    balance = trajectory.phase == BALANCE
    settled = balance & (trajectory.t > trajectory.catch_time() + 1.0)
    np.testing.assert_array_equal(trajectory.voltage[balance], trajectory.applied[balance])
    np.testing.assert_allclose(trajectory.voltage[balance] - trajectory.u_law[balance],
                               THESIS_DISTURBANCE)
    peak = np.abs(trajectory.u_law[settled]).max()
    print(f'{mode} mu {mu}: largest balance-law output after the first second {peak:.2f} V')
    assert peak < NOMINAL.voltage_limit / 2
    if mode == 'conditional':
        assert peak <= 3.0 + 1e-12  # k = 3


@pytest.mark.slow
@pytest.mark.graph
def test_swing_up_is_free_of_the_disturbance_by_default():
    trajectory = lab_run('conditional', 0.25)
    swing = trajectory.phase != BALANCE
    np.testing.assert_array_equal(trajectory.voltage[swing], trajectory.u_law[swing])


# ------------------------------------------------------------------------- none: offset
@pytest.mark.slow
@pytest.mark.graph
def test_linear_law_holds_the_offset_its_gains_predict():
    trajectory = lab_run('none', 0.25)
    predicted = none_mode_offset(thesis_gains(), THESIS_DISTURBANCE, NOMINAL.g0, NOMINAL.th4)
    steady = trajectory.t > 10.0
    measured = q1_error(trajectory)[steady].mean()
    print(f'none: steady q1 offset {measured:.4f} rad, equilibrium of its gains '
          f'{predicted:.4f} rad')
    assert predicted == pytest.approx(0.72, abs=0.01)
    assert measured == pytest.approx(predicted, rel=0.03)


# -------------------------------------------------------------------- integral: removed
@pytest.mark.slow
@pytest.mark.graph
def test_integral_law_removes_the_offset_within_20_s():
    # Quantisation makes the instantaneous error wander by about one count (5 mrad), so
    # the claim is on the 1 s moving mean of |q1 - 75 deg|, and on the ensemble's median
    # (over 24 runs the largest 1 s mean after 20 s spans 0.005-0.0084 rad).
    first, worst, offset, rms = [], [], [], []
    for trajectory in lab_ensemble('integral'):
        error = q1_error(trajectory)
        t, mean_abs = moving_mean(trajectory.t, np.abs(error))
        first.append(t[mean_abs < 0.01][0])
        worst.append(mean_abs[t > 20.0].max())
        _, mean = moving_mean(trajectory.t, error)
        offset.append(np.abs(mean[t > 20.0]).max())
        rms.append(np.sqrt(np.mean(error[trajectory.t > 20.0] ** 2)))
    print(f'integral: 1 s mean |q1 error| below 0.01 rad from {min(first):.2f}-'
          f'{max(first):.2f} s; instantaneous RMS after 20 s median {np.median(rms):.4f} rad')
    assert max(first) < 20.0
    assert np.median(worst) < 0.01
    assert np.median(offset) < RESOLUTION  # no offset left: within a count
    assert np.median(rms) < 2 * RESOLUTION


# --------------------------------------------------------------- conditional: decaying
@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('mu', [0.25, 0.15])
def test_conditional_offset_decays(mu):
    # Over 24 runs: tau 11.8-16.1 s (mu 0.25), 9.3-13.1 s (mu 0.15); the 55-60 s mean
    # |q1 error| 0.004-0.037 rad (median 0.016) and 0.046-0.072 rad (median 0.056).
    runs = lab_ensemble('conditional', mu)
    taus = [offset_decay(trajectory) for trajectory in runs]
    late = [late_mean_error(trajectory) for trajectory in runs]
    print(f'conditional mu {mu}: offset decay time constant {min(taus):.1f}-{max(taus):.1f} s;'
          f' mean |q1 error| over 55-60 s median {np.median(late):.4f} rad')
    assert all(math.isfinite(tau) and 5.0 < tau < 25.0 for tau in taus)
    assert np.median(late) < 0.08  # from 0.3 rad at the catch


@pytest.mark.slow
@pytest.mark.graph
def test_smaller_mu_decays_faster_at_first():
    taus = {mu: np.median([offset_decay(t) for t in lab_ensemble('conditional', mu)])
            for mu in (0.25, 0.15)}
    assert taus[0.15] < taus[0.25]


@pytest.mark.slow
@pytest.mark.graph
def test_conditional_mu_0_25_reaches_about_a_hundredth_of_a_radian():
    # One run reaches anywhere from 0.004 to 0.037 rad; the median of 8 runs 0.014-0.018.
    assert np.median([late_mean_error(t) for t in lab_ensemble('conditional', 0.25)]) < 0.025


@pytest.mark.slow
@pytest.mark.graph
def test_conditional_mu_0_15_stalls_with_quantised_sensing_but_not_with_exact_sensing():
    # With 1250-count encoders the quantisation noise through the high-gain observer is
    # large next to the mu = 0.15 boundary layer, while the law's weight on the manifold
    # direction is only h1 - h3 = -0.02: the offset stalls near 0.05 rad. With exact
    # sensing the same law goes on to a few mrad.
    quantised = [late_mean_error(t) for t in lab_ensemble('conditional', 0.15)]
    exact = late_mean_error(lab_run('conditional', 0.15, ideal_sensing=True))
    print(f'conditional mu 0.15, mean |q1 error| over 55-60 s: encoders '
          f'{min(quantised):.4f}-{max(quantised):.4f}, exact sensing {exact:.4f} rad')
    assert min(quantised) > 0.03
    assert exact < 0.01
    assert np.median(quantised) > 5 * exact


def test_with_exact_sensing_the_transient_improves_as_mu_decreases():
    taus, late = {}, {}
    for mu in (0.25, 0.15):
        trajectory = lab_run('conditional', mu, ideal_sensing=True)
        taus[mu] = offset_decay(trajectory)
        t, mean_abs = moving_mean(trajectory.t, np.abs(q1_error(trajectory)))
        late[mu] = mean_abs[t > 55.0].mean()
    print(f'exact sensing: decay time constant mu 0.25 {taus[0.25]:.1f} s, mu 0.15 '
          f'{taus[0.15]:.1f} s; mean |q1 error| 55-60 s {late[0.25]:.4f}, {late[0.15]:.4f} rad')
    assert taus[0.15] < taus[0.25]
    assert late[0.15] < late[0.25]


# ------------------------------------------------------------------------- mechanics
def test_runs_are_deterministic():
    settings = SupervisorSettings(integrator_mode='conditional', disturbance_voltage=-1.6)
    a = simulate(LoopConfig(duration=3.0, supervisor=settings))
    b = simulate(LoopConfig(duration=3.0, supervisor=settings))
    for name in ('t', 'x', 'y', 'xhat', 'voltage', 'applied', 'u_law', 'phase', 'sigma',
                 'zeta'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), strict=True)


def test_sample_times_are_whole_nanosecond_periods():
    trajectory = simulate(LoopConfig(duration=0.5, rate_hz=500.0))
    assert len(trajectory.t) == 251
    np.testing.assert_array_equal(trajectory.t, np.arange(251) * 2_000_000 * 1e-9)


@pytest.mark.slow
@pytest.mark.graph
def test_encoder_readings_in_the_loop_are_whole_counts_from_hanging():
    trajectory = lab_run('integral', 0.25)
    counts = (trajectory.y - np.array([-math.pi / 2, 0.0])) / RESOLUTION
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.abs(trajectory.y - trajectory.x[:, [0, 2]]).max() <= RESOLUTION / 2 * (1 + 1e-9)


def test_ideal_sensing_feeds_the_true_state():
    trajectory = lab_run('conditional', 0.25, ideal_sensing=True)
    np.testing.assert_array_equal(trajectory.xhat, trajectory.x)


@pytest.mark.parametrize('rate, period', [(500.0, 2_000_000), (200.0, 5_000_000),
                                          (1000.0, 1_000_000), (300.0, 3_333_333)])
def test_sample_period(rate, period):
    assert sample_period_ns(rate) == period


@pytest.mark.parametrize('rate', [0.0, -500.0, math.nan, math.inf, 20_000.0])
def test_bad_rate_is_refused(rate):
    with pytest.raises(ValueError):
        sample_period_ns(rate)


def test_catch_time_is_none_when_never_caught():
    assert simulate(LoopConfig(duration=0.1)).catch_time() is None


# ------------------------------------------------------------------------ benchmark
def test_bench_quick_mode_reports_sane_numbers_and_writes_json(tmp_path, capsys):
    out = tmp_path / 'nested' / 'bench.json'
    assert bench.main(['--quick', '--duration', '1.0', '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'real-time factor' in printed
    result = json.loads(out.read_text())
    assert result['benchmark'] == 'inprocess'
    assert result['rate_hz'] == 500.0 and result['mode'] == 'conditional'
    assert result['disturbance_v'] == -1.6
    assert result['samples'] == 501 and result['repeats'] == 1
    assert len(result['wall_s']) == 1 and result['wall_s'][0] > 0.0
    assert result['real_time_factor'] == pytest.approx(
        result['simulated_s'] / result['wall_median_s'])
    assert result['real_time_factor'] > 1.0  # sane, not a speed requirement
    assert result['real_time_factor_best'] >= result['real_time_factor']
    assert result['us_per_sample'] == pytest.approx(1e6 * result['wall_median_s'] / 501)
    assert result['catch_time_s'] == pytest.approx(0.604)


def test_bench_function_takes_the_median_of_repeats():
    result = bench.measure_inprocess(0.5, 1000.0, 3)
    assert len(result['wall_s']) == 3
    assert result['wall_median_s'] == sorted(result['wall_s'])[1]
    assert result['samples'] == 501
    with pytest.raises(ValueError):
        bench.measure_inprocess(0.5, 500.0, 0)
