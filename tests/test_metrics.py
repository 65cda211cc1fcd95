"""Each metric on a signal whose answer is known: constants, steps, decays, damped sines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pendubot_lab.studies.metrics import (
    balance_metrics,
    composite_score,
    effort_metrics,
    final_value,
    hysteresis_crossings,
    iae,
    joint_metrics,
    oscillations,
    overshoot,
    rms,
    score_terms,
    settling_time,
    square_integral,
    step_std,
)

DT = 0.001


def grid(duration: float) -> np.ndarray:
    return np.arange(int(round(duration / DT)) + 1) * DT


def test_constant_offset() -> None:
    t = grid(20.0)
    e = np.full_like(t, 0.3)
    m = joint_metrics(t, e, t0=2.0)
    assert m['ss_error_rad'] == pytest.approx(0.3)
    assert m['ss_error_deg'] == pytest.approx(math.degrees(0.3))
    assert m['d0_deg'] == pytest.approx(0.0, abs=1e-12)
    assert m['overshoot_deg'] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(m['overshoot_pct'])
    assert m['settling_s'] == 0.0
    assert m['reach_s'] is None  # 0.3 rad never within 2 deg of the target
    assert m['oscillations'] == 0.0
    assert m['iae_rad_s'] == pytest.approx(0.3 * 18.0)
    assert m['wander_deg'] == pytest.approx(0.0, abs=1e-12)


def test_final_value_is_the_mean_of_the_last_window_not_before_t0() -> None:
    t = grid(10.0)
    e = np.where(t < 5.0, 1.0, 3.0)
    assert final_value(t, e, window=5.0) == pytest.approx(3.0)
    assert final_value(t, e, window=2.0) == pytest.approx(3.0)
    assert final_value(t, e, t0=0.0, window=10.0) == pytest.approx(2.0, abs=1e-3)
    assert final_value(t, e, t0=8.0, window=10.0) == pytest.approx(3.0)


def test_step_down_settles_at_the_step_time() -> None:
    t = grid(20.0)
    e = np.where(t < 4.0, 1.0, 0.0)
    e_f = final_value(t, e, 1.0)
    assert e_f == 0.0
    assert settling_time(t, e, 1.0, e_f, band=0.02) == pytest.approx(3.0, abs=DT)
    assert overshoot(t, e, 1.0, e_f) == (0.0, 0.0)
    assert oscillations(t, e, 1.0, e_f, 0.02) == 0.0
    assert iae(t, e, 1.0) == pytest.approx(3.0, abs=DT)


def test_first_order_decay_settles_at_tau_ln_50() -> None:
    tau, t0 = 1.5, 1.0
    t = grid(60.0)
    e = 0.1 + 0.4 * np.exp(-(t - t0) / tau)
    m = joint_metrics(t, e, t0)
    assert m['ss_error_rad'] == pytest.approx(0.1, abs=1e-9)
    assert m['d0_deg'] == pytest.approx(math.degrees(0.4), rel=1e-6)
    assert m['overshoot_deg'] == pytest.approx(0.0, abs=1e-9)
    assert m['band_deg'] == pytest.approx(math.degrees(0.02 * 0.4), rel=1e-6)
    assert m['settling_s'] == pytest.approx(tau * math.log(50.0), abs=2 * DT)
    assert m['oscillations'] == 0.0
    assert m['iae_rad_s'] == pytest.approx(0.1 * 59.0 + 0.4 * tau, rel=1e-5)


def damped(t: np.ndarray, sigma: float, omega: float) -> np.ndarray:
    return np.exp(-sigma * t) * np.cos(omega * t)


def extrema(sigma: float, omega: float, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and |values| of the extrema k >= 1 of exp(-sigma t) cos(omega t)."""
    a = math.atan(sigma / omega)
    times = (k * math.pi - a) / omega
    return times, np.exp(-sigma * times) * math.cos(a)


def test_damped_sine_overshoot_crossings_and_settling() -> None:
    sigma, omega = 0.4, 2 * math.pi
    t = grid(40.0)
    e = damped(t, sigma, omega)
    e_f = final_value(t, e, 0.0)
    assert abs(e_f) < 1e-6
    times, peaks = extrema(sigma, omega, np.arange(1, 60))
    over, pct = overshoot(t, e, 0.0, e_f)
    assert over == pytest.approx(peaks[0], rel=1e-4)
    assert pct == pytest.approx(100.0 * peaks[0], rel=1e-4)
    band = 0.02
    counted = int(np.count_nonzero(peaks > band))  # crossing k counts if peak k clears it
    assert oscillations(t, e, 0.0, e_f, band) == counted / 2.0
    settle = settling_time(t, e, 0.0, e_f, band)
    last = counted - 1
    assert times[last] - 0.25 < settle < times[last + 1]
    m = joint_metrics(t, e, 0.0)
    assert m['overshoot_pct'] == pytest.approx(100.0 * peaks[0], rel=1e-3)
    assert m['oscillations'] == counted / 2.0


def test_hysteresis_ignores_chatter_inside_the_band() -> None:
    x = np.array([1.0, 0.05, -0.05, 0.05, -0.05, 1.0, -1.0, -0.05, 0.05, -1.0])
    assert hysteresis_crossings(x, 0.0, 0.1) == 1  # only 1.0 -> -1.0
    assert hysteresis_crossings(x, 0.0, 0.0) == 7
    assert hysteresis_crossings([0.0, 0.0, 0.0], 0.0, 0.0) == 0
    assert hysteresis_crossings([1.0, 0.0, 1.0], 0.0, 0.0) == 0  # touching is not crossing
    assert hysteresis_crossings(x + 2.0, 2.0, 0.1) == 1
    with pytest.raises(ValueError):
        hysteresis_crossings(x, 0.0, -1.0)


def test_not_settled_when_the_band_is_left_in_the_last_window() -> None:
    t = grid(20.0)
    e = np.exp(-t)
    e[(t > 15.0) & (t < 16.0)] += 0.5  # a late bump
    assert settling_time(t, e, 0.0, 0.0, band=0.02) is None
    assert settling_time(t, e, 0.0, 0.0, band=0.02, window=1.0) == pytest.approx(16.0)


def test_iae_rms_and_peak_of_a_sine() -> None:
    t = np.linspace(0.0, 2 * math.pi, 200001)
    assert iae(t, np.sin(t), 0.0) == pytest.approx(4.0, rel=1e-8)
    assert iae(t, np.sin(t), math.pi) == pytest.approx(2.0, rel=1e-8)
    assert rms(np.sin(t)) == pytest.approx(1 / math.sqrt(2), rel=1e-5)


def test_balance_metrics_of_a_run_with_a_known_offset() -> None:
    t = grid(30.0)
    ref = (math.radians(75.0), math.radians(15.0))
    q1 = ref[0] + 0.7 * (1 - np.exp(-(t - 1.0).clip(0.0) / 0.5))
    q2 = ref[1] - 0.7 * (1 - np.exp(-(t - 1.0).clip(0.0) / 0.5))
    voltage = np.where(t < 1.0, 10.0, -1.0)
    voltage[t > 20.0] = 3.0
    m = balance_metrics(t, q1, q2, voltage, 1.0, ref)
    assert m['catch_s'] == 1.0
    assert m['q1_ss_error_rad'] == pytest.approx(0.7, rel=1e-9)
    assert m['q2_ss_error_rad'] == pytest.approx(-0.7, rel=1e-9)
    assert m['q1_settling_s'] == pytest.approx(0.5 * math.log(50.0), abs=2 * DT)
    assert m['voltage_peak_v'] == 3.0  # the swing-up's 10 V is before the catch
    after = voltage[t >= 1.0]
    assert m['voltage_rms_v'] == pytest.approx(math.sqrt(np.mean(after ** 2)))
    assert m['q1_reach_s'] is None


def test_reach_time_is_about_the_target() -> None:
    t = grid(30.0)
    e = 0.5 * np.exp(-t / 2.0)
    m = joint_metrics(t, e, 0.0)
    assert m['reach_s'] == pytest.approx(2.0 * math.log(0.5 / math.radians(2.0)), abs=2 * DT)


def test_never_caught_gives_no_metrics() -> None:
    t = grid(5.0)
    m = balance_metrics(t, t, t, t, None, (0.0, 0.0))
    assert m['catch_s'] is None
    assert all(v is None for v in m.values())
    assert 'q1_iae_rad_s' in m and 'voltage_rms_v' in m


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError):
        final_value([0.0, 1.0], [1.0])
    with pytest.raises(ValueError):
        iae([0.0, 1.0], [1.0, 1.0], 5.0)
    with pytest.raises(ValueError):
        final_value([], [])


# ------------------------------------------------------------------------ effort, score
def test_step_std_is_zero_for_a_ramp_and_the_jump_size_for_alternation() -> None:
    t = grid(2.0)
    assert step_std(3.0 * t + 1.0) == pytest.approx(0.0, abs=1e-12)
    # +-a alternating: every change is +-2a, half each way -> std 2a
    chatter = 0.5 * (-1.0) ** np.arange(1001)
    assert step_std(chatter) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        step_std([1.0])


def test_square_integral_of_a_sine_pair_is_its_length() -> None:
    t = grid(10.0)
    w = 2.0 * math.pi
    qdot = np.column_stack([np.sin(w * t), np.cos(w * t)])  # qdot^T qdot = 1
    assert square_integral(t, qdot, 2.0) == pytest.approx(8.0, rel=1e-9)
    assert square_integral(t, 3.0 * np.ones_like(t), 4.0) == pytest.approx(9.0 * 6.0)


def test_effort_of_a_square_wave_command_after_the_catch() -> None:
    t = grid(10.0)
    voltage = np.where(t < 1.0, 9.0, 2.0)  # 2 V after the catch at 1 s
    voltage[t >= 1.0] += 0.5 * (-1.0) ** np.arange(np.count_nonzero(t >= 1.0))
    qdot = np.zeros((t.size, 2))
    qdot[:, 1] = np.where(t >= 5.0, 2.0, 0.0)
    m = effort_metrics(t, voltage, qdot, 1.0)
    # |V| is 2.5 and 1.5 in turn: mean 2 V over 9 s
    assert m['voltage_abs_integral_v_s'] == pytest.approx(18.0, rel=1e-3)
    assert m['voltage_smoothness_v'] == pytest.approx(1.0)
    assert m['velocity_cost_rad2_s'] == pytest.approx(4.0 * 5.0, rel=1e-3)
    assert effort_metrics(t, voltage, qdot, None) == dict.fromkeys(m)


def test_score_terms_follow_tanh_of_pi_w_c_over_n() -> None:
    terms = score_terms([0.0, 0.25, 1.0, None, 2.0], [1.0, 1.0, 1.0, 1.0, 4.0],
                        [1.0, 1.0, 1.0, 1.0, 0.5])
    assert terms == pytest.approx([0.0, math.tanh(math.pi / 4), math.tanh(math.pi), 1.0,
                                   math.tanh(math.pi / 4)])
    assert score_terms([5.0, 1.0], [1.0, 2.0], [0.0, 1.0]) == [math.tanh(math.pi / 2)]


def test_composite_score_is_one_minus_the_mean_term_times_success() -> None:
    assert composite_score([0.0, 0.0], [1.0, 1.0]) == 1.0
    assert composite_score([0.0, math.inf], [1.0, 1.0]) == pytest.approx(0.5)
    assert composite_score([0.5, 0.5], [1.0, 2.0]) == pytest.approx(
        1.0 - (math.tanh(math.pi / 2) + math.tanh(math.pi / 4)) / 2.0)
    assert composite_score([0.0], [1.0], success=False) == 0.0
    # more cost never scores higher
    scores = [composite_score([c, 1.0], [2.0, 3.0]) for c in np.linspace(0.0, 5.0, 11)]
    assert all(a > b for a, b in zip(scores, scores[1:], strict=False))


@pytest.mark.parametrize(('costs', 'normalisers', 'weights'), [
    ([1.0], [0.0], None), ([1.0], [1.0], [-1.0]), ([-1.0], [1.0], None),
    ([math.nan], [1.0], None), ([1.0, 2.0], [1.0], None), ([1.0], [1.0], [0.0])])
def test_a_score_of_bad_costs_or_normalisers_is_refused(costs, normalisers, weights) -> None:
    with pytest.raises(ValueError):
        composite_score(costs, normalisers, weights)
