"""The sim's loop latency window, without ROS: encoders publish to the answering command, a
late answer counted from the oldest unanswered sample, one diagnostics period at a time."""

from __future__ import annotations

import math

import pytest

from pendubot_sim.loop_latency import LatencyWindow

US = 1_000  # [ns]


def test_a_period_without_answers_reports_no_latency() -> None:
    values = LatencyWindow().take()
    assert values['loop_latency_samples'] == 0
    assert math.isnan(values['loop_latency_us_median'])
    assert math.isnan(values['loop_latency_us_p99'])


def test_an_answer_counts_from_its_sample_s_publish() -> None:
    window = LatencyWindow()
    window.published(5_000 * US)
    window.answered(5_150 * US)
    assert window.take() == {'loop_latency_samples': 1, 'loop_latency_us_median': 150.0,
                             'loop_latency_us_p99': 150.0}


def test_a_late_answer_counts_from_the_oldest_unanswered_sample() -> None:
    window = LatencyWindow()
    window.published(0)
    window.published(2_000 * US)  # realtime: the next sample came before any answer
    window.answered(2_300 * US)
    window.answered(2_400 * US)  # a second answer to nothing new: not a latency
    assert window.take()['loop_latency_us_median'] == pytest.approx(2_300.0)


def test_no_latency_once_the_watchdog_gave_up_on_the_answer() -> None:
    window = LatencyWindow()
    window.published(0)
    window.forget_unanswered()
    window.answered(60_000 * US)
    assert window.take()['loop_latency_samples'] == 0


def test_median_and_p99_of_a_period_and_a_new_period_after_it() -> None:
    window = LatencyWindow()
    for i, latency_us in enumerate(reversed(range(1, 101))):  # 100 .. 1 us, any order
        t = i * 10_000 * US
        window.published(t)
        window.answered(t + latency_us * US)
    values = window.take()
    assert values['loop_latency_samples'] == 100
    assert values['loop_latency_us_median'] == pytest.approx(51.0)  # the upper median
    assert values['loop_latency_us_p99'] == pytest.approx(100.0)
    assert window.take()['loop_latency_samples'] == 0
