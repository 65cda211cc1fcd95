"""The course's law exercises: submissions that do not load are refused with the reason,
the held window is found as the docs say, the report carries every criterion beside its
threshold, and the instructor's key passes where the wrong answers fail."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from pendubot_controller.supervisor import PHASES
from pendubot_lab.course.exercises import EXERCISES, exercise
from pendubot_lab.course.grading import (
    CheckOptions,
    CheckResult,
    Criterion,
    Spread,
    SubmissionError,
)
from pendubot_lab.course.law_submission import held_window, load_law
from pendubot_lab.course.report import write_report
from pendubot_lab.course.student_rig import DEMO_SECRET, student_rig

# Unit tests, but for those marked graph (their ensembles on worker processes): a mark on
# the module would select those too with -m unit.

KEY = Path(__file__).resolve().parents[1] / 'examples' / 'course_key'
LAW = KEY / 'balance_law.py'


def make_key(student: str, folder: Path) -> dict[str, Path]:
    spec = importlib.util.spec_from_file_location('course_make_key', KEY / 'make_key.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.key_submissions(student, DEMO_SECRET, folder)


def test_the_exercises_are_known_by_id_and_an_unknown_one_is_named() -> None:
    assert {'balance', 'integral', 'conditional'} <= set(EXERCISES)
    with pytest.raises(ValueError, match="unknown exercise 'bogus'.*balance"):
        exercise('bogus')


@pytest.mark.parametrize('text, reason', [
    ('law: [unclosed', 'not readable YAML'),
    ('just a string', 'expected a mapping'),
    (f'law: {LAW}\n', r"missing key\(s\) \['parameters'\]"),
    (f'law: {LAW}\nparameters: {{}}\nextra: 1\n', r"extra key\(s\) \['extra'\]"),
    (f'law: {LAW}\nparameters: {{th1: 0.03}}\n', r"parameters missing \['th2'"),
    (f'law: {LAW}\nparameters: {{th1: 0.03, th2: 0.01, th3: 0.01, th4: 0.2, th5: 0.06, '
     'k: 1}\n', r"extra \['k'\]"),
    ('law: nowhere.py\nparameters: {}\n', 'no such law file'),
])
def test_a_yaml_submission_that_does_not_load_is_refused_with_the_reason(
        tmp_path: Path, text: str, reason: str) -> None:
    path = tmp_path / 'submission.yaml'
    path.write_text(text)
    with pytest.raises(SubmissionError, match=reason):
        load_law(path)


def test_a_law_file_needs_one_law_class_and_must_import(tmp_path: Path) -> None:
    two = tmp_path / 'two.py'
    two.write_text('class A:\n    def output(self, e): return 0.0\n'
                   'class B:\n    def output(self, e): return 0.0\n')
    with pytest.raises(SubmissionError, match=r"one law class.*\['A', 'B'\]"):
        load_law(two)
    assert load_law(Path(f'{two}:B')).spec.endswith('two.py:B')
    broken = tmp_path / 'broken.py'
    broken.write_text('raise RuntimeError("my bug")\n')
    with pytest.raises(SubmissionError, match='does not load.*my bug'):
        load_law(broken)
    with pytest.raises(SubmissionError, match=r"declares no parameter\(s\) \['mu'\]"):
        load_law(LAW, required=('mu',))


def test_the_held_window_starts_at_the_first_catch_the_law_holds() -> None:
    t = np.arange(0, 40.0, 0.5)
    phase = np.full(t.shape, PHASES.index('swing_up'))
    balance = PHASES.index('balance')
    phase[(t >= 2.0) & (t < 3.0)] = balance     # lost during the capture: the swing-up's
    phase[(t >= 5.0) & (t < 8.0)] = balance     # handed over, then fell: the law's
    phase[t >= 10.0] = balance                  # handed over and held
    assert held_window(t, phase, 1.5, 20.0) == (True, (20, 63))
    assert held_window(t, phase, 1.5, 40.0) == (True, None)
    assert held_window(t, phase, 1.5, 20.0, deadline=4.0) == (False, None)


def test_the_report_gives_each_criterion_measured_beside_its_threshold(tmp_path: Path) -> None:
    result = CheckResult('balance', 'ada', [
        Criterion('e_ss', Spread.of([0.1, 0.2, 0.9]), 0.6, 'deg', True, 'median under 0.6'),
        Criterion('balanced', 0.5, 0.9, 'share of runs', False, 'at least 90 %')])
    written = write_report(result, tmp_path, 'law.py', 1.0)
    report = json.loads((tmp_path / 'report.json').read_text())
    assert report['passed'] is False and report['failing'] == ['balanced']
    assert report['criteria'][0]['measured'] == {'median': 0.2, 'p5': pytest.approx(0.11),
                                                 'p95': pytest.approx(0.83), 'runs': 3}
    text = (tmp_path / 'report.md').read_text()
    assert '| e_ss | 0.2 [0.11, 0.83] (3 runs) deg | 0.6 deg |' in text
    assert '# balance: FAIL' in text and len(written) == 2


#: exercise -> the criterion the wrong answer fails.
WRONG_FAILS = {'balance': 'e_ss', 'integral': 'balanced', 'conditional': 'own integrator'}


@pytest.mark.graph  # its ensembles on a pool of 2 worker processes
@pytest.mark.slow
@pytest.mark.parametrize('student', ['ada', 'cy', 'bob'])
@pytest.mark.parametrize('name', sorted(WRONG_FAILS))
def test_the_key_passes_and_the_wrong_answer_fails_with_its_criterion(
        tmp_path: Path, name: str, student: str) -> None:
    submissions = make_key(student, tmp_path)
    rig = student_rig(student, DEMO_SECRET)
    options = CheckOptions(runs=8, workers=2)  # as lab check runs it (the same bits)
    key = exercise(name).check(submissions[name], rig, options)
    assert key.passed, [c.text() for c in key.criteria]
    wrong = exercise(name).check(submissions[f'wrong_{name}'], rig, options)
    assert not wrong.passed
    assert WRONG_FAILS[name] in [c.name for c in wrong.failing()]
