"""The ``swing-up`` exercise: the key's swing-up passes ``check`` for three students, the
wrong one (the thesis's throw as it stands) fails on the catch; a file that is no swing-up
is refused with its reason."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pendubot_controller.supervisor import PHASES
from pendubot_lab.course.grading import CheckOptions, SubmissionError
from pendubot_lab.course.student_rig import DEMO_SECRET, student_rig
from pendubot_lab.course.swing_up_exercise import (
    CATCH_WITHIN,
    EXERCISE,
    HOLD,
    SHARE,
    check,
    held_catch,
)

# Unit tests, but for those marked graph (their ensembles on worker processes): a mark on
# the module would select those too with -m unit.

KEY = Path(__file__).resolve().parents[1] / 'examples' / 'course_key'
STUDENTS = ('ada', 'grace', 'emmy')
#: The key checks' ensembles, on a pool of 2 worker processes (the same bits as in one).
OPTIONS = CheckOptions(runs=4, workers=2)


@pytest.mark.graph
@pytest.mark.parametrize('student', STUDENTS)
def test_the_key_swing_up_passes_for_three_students(student: str) -> None:
    result = check(KEY / 'swing_up_reference.py', student_rig(student, DEMO_SECRET), OPTIONS)
    assert result.passed, [c.text() for c in result.criteria] + result.notes
    share, first = result.criteria
    assert share.measured == 1.0 and share.threshold == SHARE
    assert first.measured.runs == OPTIONS.runs and first.measured.p95 < CATCH_WITHIN


@pytest.mark.graph
@pytest.mark.parametrize('student', STUDENTS)
def test_the_wrong_swing_up_fails_on_the_catch(student: str) -> None:
    result = check(KEY / 'swing_up_wrong.py', student_rig(student, DEMO_SECRET), OPTIONS)
    assert not result.passed
    assert 'caught and balanced' in [c.name for c in result.failing()]
    assert result.criteria[0].measured < SHARE


def test_a_catch_counts_only_within_its_time_and_held_for_the_whole_hold() -> None:
    t = np.arange(0.0, 16.0, 0.5)
    balance, swing = PHASES.index('balance'), PHASES.index('swing_up')
    phase = np.full(t.size, swing)
    phase[(t >= 1.0) & (t < 3.0)] = balance  # caught at 1 s, fell at 3 s
    phase[t >= 4.5] = balance  # caught again at 4.5 s, held to the end
    assert held_catch(t, phase) == (1.0, 4.5)
    phase[t >= 4.5] = swing
    phase[t >= 5.5] = balance  # too late
    assert held_catch(t, phase) == (1.0, None)
    assert held_catch(t, np.full(t.size, swing)) == (None, None)
    assert HOLD == 10.0 and CATCH_WITHIN == 5.0


NOT_A_SWING_UP = 'class Nothing:\n    pass\n'
TWO = """
from pendubot_controller.swing_up_api import SwingUp

class A(SwingUp):
    def voltage(self, x, dt):
        return 0.0

class B(A):
    pass
"""
ABSTRACT = """
from pendubot_controller.swing_up_api import SwingUp

class Lazy(SwingUp):
    pass
"""
BROKEN = 'import no_such_module\n'
RAISES = """
from pendubot_controller.swing_up_api import SwingUp

class Fussy(SwingUp):
    def __init__(self, settings, q1_ref, params):
        raise RuntimeError('no rig for me')

    def voltage(self, x, dt):
        return 0.0
"""


@pytest.mark.parametrize(('name', 'text', 'reason'), [
    ('none.py', NOT_A_SWING_UP, r'expected one SwingUp subclass in the file, found none'),
    ('two.py', TWO, r"found \['A', 'B'\]; name it as two.py:Class"),
    ('lazy.py', ABSTRACT, 'Lazy does not write voltage'),
    ('broken.py', BROKEN, "does not import: ModuleNotFoundError: No module named "
                          "'no_such_module'"),
    ('fussy.py', RAISES, 'does not construct: RuntimeError: no rig for me'),
    ('notes.txt', 'hello', 'a swing-up is a Python file'),
])
def test_a_file_that_is_no_swing_up_is_refused_with_its_reason(
        name: str, text: str, reason: str, tmp_path: Path) -> None:
    path = tmp_path / name
    path.write_text(text, encoding='utf-8')
    with pytest.raises(SubmissionError, match=reason):
        check(path, student_rig('ada', DEMO_SECRET), OPTIONS)


def test_a_named_class_of_a_file_with_two_is_taken_and_a_missing_file_refused(
        tmp_path: Path) -> None:
    path = tmp_path / 'two.py'
    path.write_text(TWO, encoding='utf-8')
    result = check(f'{path}:B', student_rig('ada', DEMO_SECRET), CheckOptions(runs=1))
    assert not result.passed  # 0 V never swings up
    assert result.criteria[1].measured.runs == 0
    with pytest.raises(SubmissionError, match='no such swing-up file'):
        check(tmp_path / 'gone.py', student_rig('ada', DEMO_SECRET), OPTIONS)


def test_a_swing_up_that_raises_is_reported_not_a_traceback(tmp_path: Path) -> None:
    path = tmp_path / 'bad.py'
    path.write_text('from pendubot_controller.swing_up_api import SwingUp\n\n'
                    'class Bad(SwingUp):\n'
                    '    def voltage(self, x, dt):\n'
                    "        raise ZeroDivisionError('oops')\n", encoding='utf-8')
    result = check(path, student_rig('ada', DEMO_SECRET), CheckOptions(runs=1))
    assert not result.passed
    assert any('ZeroDivisionError: oops' in note for note in result.notes)


def test_the_exercise_names_its_handout() -> None:
    assert EXERCISE.id == 'swing-up' and EXERCISE.check is check
    assert (Path(__file__).resolve().parents[1] / EXERCISE.handout).is_file()
