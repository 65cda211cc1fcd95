"""The conditional integrator's offset decay: the linear prediction against an independent
derivation, the fit against known signals, and the emulator against the prediction."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from pendubot_controller.gains import linearised_at, thesis_gains
from pendubot_lab.studies.experiment import SWEEP_BASE, case_metrics, run_in_process
from pendubot_lab.studies.offset_decay import (
    fitted_offset_time_constant,
    linear_offset_time_constant,
)
from pendubot_model.model import THESIS_TARGET_Q1

GAINS = thesis_gains()


def slowest_zero_time_constant() -> float:
    """-1 / the slowest transmission zero of y = h . e, from the Rosenbrock pencil."""
    A, B = linearised_at(THESIS_TARGET_Q1)
    M = np.block([[A, B], [GAINS.h.reshape(1, 4), np.zeros((1, 1))]])
    N = np.block([[np.eye(4), np.zeros((4, 1))], [np.zeros((1, 5))]])
    zeros = scipy.linalg.eigvals(M, N)
    zeros = zeros[np.isfinite(zeros)]
    return -1.0 / float(np.max(zeros.real))


def test_the_thesis_loop_removes_the_offset_with_a_14_6_s_time_constant():
    assert linear_offset_time_constant(GAINS, 0.25, 1.0) == pytest.approx(14.6, abs=0.05)


def test_no_gamma_beats_the_slowest_zero_of_the_output():
    floor = slowest_zero_time_constant()
    assert floor == pytest.approx(6.7, abs=0.05)
    taus = [linear_offset_time_constant(GAINS, 0.25, g) for g in (0.5, 1, 2, 4, 8, 16, 1e3)]
    assert all(a > b for a, b in zip(taus, taus[1:], strict=False))  # faster with gamma
    assert all(t > floor for t in taus)                 # ... never past the zero
    assert taus[-1] == pytest.approx(floor, rel=0.01)


def test_the_fit_returns_the_time_constant_of_a_decaying_offset():
    t = np.arange(0.0, 40.0, 0.002)
    e = 0.3 * np.exp(-(t - 1.0) / 9.0) * (1 + 0.05 * np.sin(40 * t))
    assert fitted_offset_time_constant(t, e, 1.0) == pytest.approx(9.0, rel=0.02)
    assert fitted_offset_time_constant(t, e, None) is None
    assert fitted_offset_time_constant(t, np.full_like(t, 0.01), 1.0) is None  # below floor
    assert fitted_offset_time_constant(t, 0.1 + 0.001 * t, 1.0) is None         # growing


@pytest.mark.parametrize('gamma', [1.0, 4.0])
def test_the_emulator_follows_the_linear_prediction(gamma):
    # 8-run sweeps gave medians of 14.1 s (gamma 1; predicted 14.6) and 7.9 s (gamma 4;
    # 8.6); one run lies within about 15 % of the median.
    taus = [case_metrics(c, run_in_process(c, 32.0))['offset_tau_s']
            for c in (replace(SWEEP_BASE, gamma=gamma, run=r) for r in range(3))]
    predicted = linear_offset_time_constant(GAINS, 0.25, gamma)
    assert all(t is not None for t in taus)
    assert abs(np.median(taus) / predicted - 1.0) < 0.2
