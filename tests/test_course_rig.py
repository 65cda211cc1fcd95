"""A student's rig: the same for the same student and secret, another for another student
or another secret, within the documented spreads, and its id checked."""

from __future__ import annotations

import math

import pytest

from pendubot_lab.course.student_rig import (
    AMPLIFIER_LAG_RANGE,
    COULOMB_RANGE,
    DEMO_SECRET,
    SECRET_ENV,
    TARGET_Q1_RANGE,
    TH_SPREAD,
    VISCOUS_RANGE,
    ZERO_OFFSET_COUNTS,
    course_secret,
    rig_loop_config,
    student_rig,
)
from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_model.model import NOMINAL
from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV

pytestmark = pytest.mark.unit

STUDENTS = [f'student-{i:03d}' for i in range(200)]


def test_the_same_student_and_secret_always_give_the_same_rig() -> None:
    assert student_rig('ada.lovelace', DEMO_SECRET) == student_rig('ada.lovelace', DEMO_SECRET)


def test_another_student_or_another_secret_gives_another_rig() -> None:
    rigs = {student_rig(s, DEMO_SECRET) for s in STUDENTS}
    assert len({r.th_scale for r in rigs}) == len(STUDENTS)
    assert len({r.target_q1 for r in rigs}) == len(STUDENTS)
    a, b = student_rig('ada', DEMO_SECRET), student_rig('ada', 'the class of 2027')
    assert a.th_scale != b.th_scale and a.viscous != b.viscous


def test_every_hidden_value_lies_in_its_documented_range_and_spreads_over_it() -> None:
    count = 2 * math.pi / ENCODER_COUNTS_PER_REV
    rigs = [student_rig(s, DEMO_SECRET, amplifier_lag=True) for s in STUDENTS]
    th = [scale for r in rigs for scale in r.th_scale]
    assert 1 - TH_SPREAD <= min(th) and max(th) <= 1 + TH_SPREAD
    assert max(th) - min(th) > 1.8 * TH_SPREAD  # the draws cover the spread
    for joint in range(2):
        for values, (low, high) in (([r.viscous[joint] for r in rigs], VISCOUS_RANGE[joint]),
                                    ([r.coulomb[joint] for r in rigs], COULOMB_RANGE[joint])):
            assert low <= min(values) and max(values) <= high
            assert max(values) - min(values) > 0.8 * (high - low)
        zero = [r.encoder_zero_offset[joint] for r in rigs]
        assert max(abs(z) for z in zero) <= ZERO_OFFSET_COUNTS * count
    targets = [r.target_q1 for r in rigs]
    assert TARGET_Q1_RANGE[0] <= min(targets) and max(targets) <= TARGET_Q1_RANGE[1]
    lags = [r.amplifier_time_constant for r in rigs]
    assert AMPLIFIER_LAG_RANGE[0] <= min(lags) and max(lags) <= AMPLIFIER_LAG_RANGE[1]
    assert student_rig('ada', DEMO_SECRET).amplifier_time_constant == 0.0


def test_the_true_arm_is_the_nominal_one_scaled_with_the_rigs_friction() -> None:
    rig = student_rig('ada', DEMO_SECRET)
    params = rig.params()
    for i, scale in enumerate(rig.th_scale, start=1):
        assert getattr(params, f'th{i}') == pytest.approx(getattr(NOMINAL, f'th{i}') * scale)
    assert params.viscous == rig.viscous and params.coulomb == rig.coulomb


def test_a_loop_on_the_rig_runs_the_true_arm_and_the_rigs_encoder_zeros() -> None:
    rig = student_rig('ada', DEMO_SECRET)
    config = rig_loop_config(rig, LoopConfig(encoder_zero_offset=(0.001, -0.002)))
    true_params, _ = config.true_rig()
    assert true_params == rig.params()
    assert config.encoder_zero_offset == pytest.approx(
        (0.001 + rig.encoder_zero_offset[0], -0.002 + rig.encoder_zero_offset[1]))


@pytest.mark.parametrize('bad', ['', 'a b', 'ada/..', 'ada;rm', 'é', '\n'])
def test_a_bad_student_id_is_refused_with_the_rule(bad: str) -> None:
    with pytest.raises(ValueError, match='letters, digits'):
        student_rig(bad, DEMO_SECRET)


def test_the_secret_is_the_option_then_the_environment_then_the_demo() -> None:
    assert course_secret('given', {SECRET_ENV: 'env'}) == 'given'
    assert course_secret(None, {SECRET_ENV: 'env'}) == 'env'
    assert course_secret(None, {}) == DEMO_SECRET
    with pytest.raises(ValueError, match='empty'):
        course_secret('', {})
