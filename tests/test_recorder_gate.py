"""The lockstep sim's recorder gate, without ROS: the loop never runs more than a window ahead
of its slowest recorder, and a recorder that leaves or goes silent stops holding it."""

from __future__ import annotations

import math

import pytest

from pendubot_sim.recorder_gate import RECORDER_GRACE, RecorderGate

STEP = 2_000_000  # [ns] 500 Hz
WINDOW = 16


def test_without_recorders_the_loop_is_never_held() -> None:
    gate = RecorderGate(WINDOW)
    assert len(gate) == 0 and gate.limit_ns == math.inf
    assert gate.admit(1.0, 10**15)
    assert gate.held is None and gate.holds == 0
    assert gate.release(10**15) is None


def test_the_loop_runs_at_most_a_window_ahead_of_a_recorder() -> None:
    gate = RecorderGate(WINDOW)
    assert gate.report('rec', 0, 0, now_s=0.0, step_ns=STEP)  # new: it has step 0 on
    last_free = (WINDOW - 1) * STEP
    assert gate.admit(0.5, last_free)
    assert not gate.admit(0.5, last_free + STEP)
    assert gate.held == 0.5 and gate.holds == 1


def test_a_held_answer_is_the_newest_and_counts_as_one_hold() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('rec', 0, 0, 0.0, STEP)
    t = WINDOW * STEP
    assert not gate.admit(1.0, t)
    assert not gate.admit(2.0, t)  # e.g. the watchdog's 0 V while held, or a resend
    assert gate.held == 2.0 and gate.holds == 1
    assert gate.release(t) is None  # the recorder has not caught up
    assert gate.held == 2.0


def test_a_recorder_catching_up_releases_the_held_answer_once() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('rec', 0, 0, 0.0, STEP)
    t = WINDOW * STEP
    gate.admit(-1.25, t)
    assert not gate.report('rec', STEP, t, 0.1, STEP)  # known recorder: not new
    assert gate.release(t) == -1.25
    assert gate.held is None and gate.release(t) is None
    assert gate.admit(-1.25, t)  # the step the node then takes


def test_the_slowest_recorder_sets_the_limit_and_progress_never_goes_back() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('fast', 100 * STEP, 100 * STEP, 0.0, STEP)
    gate.report('slow', 10 * STEP, 100 * STEP, 0.0, STEP)
    assert gate.limit_ns == (10 + WINDOW - 1) * STEP
    gate.report('slow', 5 * STEP, 100 * STEP, 0.1, STEP)  # an older report, late
    assert gate.limit_ns == (10 + WINDOW - 1) * STEP
    assert len(gate) == 2


def test_a_new_recorder_without_a_stamp_has_what_comes_from_the_current_sample_on() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('rec', None, 40 * STEP, 0.0, STEP)
    assert gate.limit_ns == (40 + WINDOW - 1) * STEP
    gate.report('rec', None, 90 * STEP, 0.1, STEP)  # no stamp yet: still from sample 40
    assert gate.limit_ns == (40 + WINDOW - 1) * STEP


def test_a_report_naming_no_recorder_is_refused_and_changes_nothing() -> None:
    gate = RecorderGate(WINDOW)
    with pytest.raises(ValueError, match='names no recorder'):
        gate.report('', 0, 0, 0.0, STEP)
    assert len(gate) == 0 and gate.limit_ns == math.inf


def test_a_window_below_one_step_is_refused() -> None:
    with pytest.raises(ValueError, match='window'):
        RecorderGate(0)


def test_a_recorder_that_left_is_dropped_and_the_loop_goes_on() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('gone', 0, 0, 0.0, STEP)
    gate.report('here', 50 * STEP, 50 * STEP, 0.0, STEP)
    t = WINDOW * STEP
    gate.admit(0.7, t)
    now = RECORDER_GRACE + 0.1
    gate.report('here', 50 * STEP, t, now, STEP)  # heard just now: not the one that left
    departures = gate.sweep(publishers=1, now_s=now, timeout_s=10.0, step_ns=STEP)
    assert [(d.name, d.left) for d in departures] == [('gone', True)]
    assert gate.dropped == 0 and len(gate) == 1
    assert gate.release(t) == 0.7


def test_a_recorder_within_the_grace_is_not_taken_for_one_that_left() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('rec', 0, 0, 0.0, STEP)
    assert gate.sweep(0, RECORDER_GRACE / 2, 10.0, STEP) == []
    assert len(gate) == 1


def test_a_silent_recorder_is_dropped_after_the_timeout_with_its_silence() -> None:
    gate = RecorderGate(WINDOW)
    gate.report('rec', 0, 0, 0.0, STEP)
    assert gate.sweep(1, 9.0, 10.0, STEP) == []
    (dropped,) = gate.sweep(1, 12.5, 10.0, STEP)
    assert (dropped.name, dropped.left, dropped.silent_s) == ('rec', False, 12.5)
    assert gate.dropped == 1 and len(gate) == 0 and gate.limit_ns == math.inf
