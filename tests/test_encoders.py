"""Incremental encoders: integer counts from the power-up angle, half-count accuracy."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pendubot_sim.encoders import Encoders

HANGING = (-math.pi / 2, 0.0)
angles = st.floats(-50.0, 50.0, allow_nan=False)


def test_lab_resolution_is_1250_counts_per_revolution():
    enc = Encoders()
    assert enc.counts_per_rev == 1250
    assert enc.resolution == pytest.approx(2 * math.pi / 1250)
    assert enc.resolution == pytest.approx(5.03e-3, abs=5e-6)
    assert enc.initial == HANGING


@settings(max_examples=500, deadline=None)
@given(angles, angles)
def test_counts_are_integers(q1, q2):
    c1, c2 = Encoders().counts(q1, q2)
    assert type(c1) is int and type(c2) is int


@settings(max_examples=500, deadline=None)
@given(angles, angles, st.sampled_from([4, 360, 1250, 4096, 10000]))
def test_error_never_exceeds_half_a_count(q1, q2, counts_per_rev):
    enc = Encoders(counts_per_rev, initial=(0.3, -1.1))
    m1, m2 = enc.read(q1, q2)
    half = 0.5 * enc.resolution * (1 + 1e-9)
    assert abs(m1 - q1) <= half
    assert abs(m2 - q2) <= half


def test_error_never_exceeds_half_a_count_on_a_dense_sweep():
    enc = Encoders()
    q = np.linspace(-4 * math.pi, 4 * math.pi, 200_001)
    got = np.array([enc.read(a, -a)[0] for a in q[::50]])
    assert np.abs(got - q[::50]).max() <= 0.5 * enc.resolution * (1 + 1e-9)
    both = enc.read_array(np.stack([q, -q], axis=-1))
    assert np.abs(both - np.stack([q, -q], axis=-1)).max() <= 0.5 * enc.resolution * (1 + 1e-9)
    # Each reading is a whole number of counts away from the power-up angle.
    counts = (both - np.array(HANGING)) / enc.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_readings_start_from_the_power_up_angle():
    enc = Encoders(initial=HANGING)
    assert enc.counts(*HANGING) == (0, 0)
    assert enc.read(*HANGING) == HANGING
    start = (0.123456, -2.5)
    enc = Encoders(initial=start)
    assert enc.read(*start) == start  # exact, not rounded onto a grid from zero
    one = enc.resolution
    assert enc.counts(start[0] + 3 * one, start[1] - 7 * one) == (3, -7)
    m1, m2 = enc.read(start[0] + 3.2 * one, start[1] - 6.8 * one)
    assert m1 == pytest.approx(start[0] + 3 * one, abs=1e-12)
    assert m2 == pytest.approx(start[1] - 7 * one, abs=1e-12)


def test_angles_below_half_a_count_from_power_up_read_as_power_up():
    enc = Encoders()
    tiny = 0.49 * enc.resolution
    assert enc.read(HANGING[0] + tiny, HANGING[1] - tiny) == HANGING


@settings(max_examples=200, deadline=None)
@given(angles, angles)
def test_read_array_agrees_with_read(q1, q2):
    enc = Encoders(1250, initial=(0.7, 0.1))
    np.testing.assert_allclose(enc.read_array(np.array([q1, q2])), enc.read(q1, q2),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize('counts_per_rev', [4, 1000, 1250, 4096, 100_000])
def test_resolution_is_configurable(counts_per_rev):
    enc = Encoders(counts_per_rev)
    assert enc.counts_per_rev == counts_per_rev
    assert enc.resolution == pytest.approx(2 * math.pi / counts_per_rev)
    assert enc.counts(HANGING[0] + 2 * math.pi, 0.0) == (counts_per_rev, 0)


def test_finer_encoders_measure_closer():
    q = np.linspace(-1.0, 1.0, 10_001)
    worst = [np.abs(Encoders(n, (0.0, 0.0)).read_array(np.stack([q, q], -1))[:, 0] - q).max()
             for n in (1250, 5000, 20000)]
    assert worst[0] > worst[1] > worst[2]


@pytest.mark.parametrize('counts_per_rev', [0, 3, -1250, 1250.5, True, math.nan])
def test_bad_resolution_is_refused(counts_per_rev):
    with pytest.raises(ValueError):
        Encoders(counts_per_rev)


@pytest.mark.parametrize('initial', [(0.0,), (0.0, 0.0, 0.0), (math.nan, 0.0),
                                     (0.0, math.inf)])
def test_bad_initial_angles_are_refused(initial):
    with pytest.raises(ValueError):
        Encoders(1250, initial)
