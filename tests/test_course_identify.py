"""The ``identify`` exercise: the excitation stays within its safe limits and its recording
is what a student fits to; the key's fit passes ``check`` for three students, the wrong key
(friction left out) fails on friction; a malformed, incomplete or over-full YAML or one of
non-numbers is refused with its reason."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pendubot_controller.law_registry import load_object
from pendubot_lab.course.excitation import (
    KINDS,
    Q1_BAND,
    VOLTAGE_LIMIT,
    Excitation,
    excitation_spec,
    excite,
    read_recording,
    recording,
    write_recording,
)
from pendubot_lab.course.grading import CheckOptions, SubmissionError
from pendubot_lab.course.identify_exercise import EXERCISE, KEYS, check
from pendubot_lab.course.student_rig import DEMO_SECRET, student_rig

pytestmark = pytest.mark.unit

KEY = Path(__file__).resolve().parents[1] / 'examples' / 'course_key'
STUDENTS = ('ada', 'grace', 'emmy')


@pytest.fixture(scope='module')
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[np.ndarray]]:
    """student -> the three excitations' recordings, written as CSV and read back."""
    found = {}
    for student in STUDENTS:
        folder = tmp_path_factory.mktemp(student)
        rig = student_rig(student, DEMO_SECRET)
        found[student] = [read_recording(write_recording(excite(rig, kind),
                                                         folder / f'{kind}.csv'))
                          for kind in KINDS]
    return found


def key_fit(friction: bool, data: list[np.ndarray], student: str, tmp_path: Path) -> Path:
    """The key's YAML for ``student``, fitted to the recordings ``data``."""
    fit = load_object(f'{KEY / "identify_fit.py"}:fit')
    values = fit(data, friction=friction)  # type: ignore[operator]
    out = tmp_path / f'{student}.yaml'
    out.write_text(yaml.safe_dump(values), encoding='utf-8')
    return out


@pytest.mark.parametrize('student', STUDENTS)
def test_the_key_fit_passes_for_three_students(student: str, recordings: dict,
                                               tmp_path: Path) -> None:
    result = check(key_fit(True, recordings[student], student, tmp_path),
                   student_rig(student, DEMO_SECRET), CheckOptions())
    assert result.passed, [c.text() for c in result.criteria]
    assert [c.name for c in result.criteria] == [
        'th1', 'th2', 'th3', 'th4', 'th5', 'viscous shoulder', 'viscous elbow',
        'coulomb shoulder', 'coulomb elbow']
    assert all(c.measured < c.threshold for c in result.criteria)


@pytest.mark.parametrize('student', STUDENTS)
def test_the_wrong_key_without_friction_fails_on_friction(student: str, recordings: dict,
                                                          tmp_path: Path) -> None:
    result = check(key_fit(False, recordings[student], student, tmp_path),
                   student_rig(student, DEMO_SECRET), CheckOptions())
    assert not result.passed
    failing = {c.name for c in result.failing()}
    assert {'viscous shoulder', 'viscous elbow', 'coulomb shoulder', 'coulomb elbow'} <= failing
    assert all(c.measured == pytest.approx(100.0) for c in result.criteria
               if c.name.startswith(('viscous', 'coulomb')))


def test_the_true_values_pass_and_a_3_percent_error_in_one_th_fails(tmp_path: Path) -> None:
    rig = student_rig('ada', DEMO_SECRET)
    true = rig.params()
    values = {k: float(getattr(true, k)) for k in ('th1', 'th2', 'th3', 'th4', 'th5')}
    values |= {'viscous': list(true.viscous), 'coulomb': list(true.coulomb)}
    path = tmp_path / 'true.yaml'
    path.write_text(yaml.safe_dump(values), encoding='utf-8')
    assert check(path, rig, CheckOptions()).passed
    values['th3'] *= 1.03
    values['coulomb'] = [true.coulomb[0] * 1.19, true.coulomb[1]]
    path.write_text(yaml.safe_dump(values), encoding='utf-8')
    result = check(path, rig, CheckOptions())
    assert [c.name for c in result.failing()] == ['th3']
    assert result.failing()[0].measured == pytest.approx(3.0)


GOOD = {'th1': 0.03, 'th2': 0.01, 'th3': 0.009, 'th4': 0.2, 'th5': 0.06,
        'viscous': [0.01, 0.001], 'coulomb': [0.03, 0.003]}


@pytest.mark.parametrize(('text', 'reason'), [
    ('th1: [0.03\n', 'not readable YAML'),
    ('- 1\n- 2\n', 'expected a mapping'),
    (yaml.safe_dump({k: v for k, v in GOOD.items() if k != 'th4'}), r"missing key\(s\) \['th4'\]"),
    (yaml.safe_dump(GOOD | {'th6': 1.0}), r"extra key\(s\) \['th6'\]"),
    (yaml.safe_dump(GOOD | {'th2': 'small'}), "th2 = 'small': not a finite number"),
    (yaml.safe_dump(GOOD | {'th2': True}), 'th2 = True: not a finite number'),
    (yaml.safe_dump(GOOD | {'th5': -0.06}), r'th5 = -0.06: must be > 0'),
    (yaml.safe_dump(GOOD | {'viscous': [0.01]}), r'viscous = \[0.01\]: expected \[shoulder, '
                                                  r'elbow\]'),
    (yaml.safe_dump(GOOD | {'coulomb': [0.03, None]}),
     r'coulomb\[1\] \(elbow\) = None: not a finite number'),
    (yaml.safe_dump(GOOD | {'th1': math.nan}), 'th1 = nan: not a finite number'),
])
def test_a_bad_submission_is_refused_with_its_reason(text: str, reason: str,
                                                      tmp_path: Path) -> None:
    path = tmp_path / 'fit.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(SubmissionError, match=reason):
        check(path, student_rig('ada', DEMO_SECRET), CheckOptions())


def test_a_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SubmissionError, match='not readable'):
        check(tmp_path / 'none.yaml', student_rig('ada', DEMO_SECRET), CheckOptions())


def test_the_exercise_names_its_keys_and_handout() -> None:
    assert EXERCISE.id == 'identify' and EXERCISE.check is check
    assert (Path(__file__).resolve().parents[1] / EXERCISE.handout).is_file()
    assert KEYS == ('th1', 'th2', 'th3', 'th4', 'th5', 'viscous', 'coulomb')


# ------------------------------------------------------------------------ excitation
@pytest.mark.parametrize('kind', list(KINDS))
def test_each_excitation_keeps_the_hanging_arm_within_its_limits(kind: str) -> None:
    rig = student_rig('ada', DEMO_SECRET)
    traj = excite(rig, kind, 20.0)
    assert np.abs(traj.applied).max() <= VOLTAGE_LIMIT
    assert np.abs(traj.applied).max() > 0.1  # it does excite
    assert np.abs(traj.x[:, 0] + math.pi / 2).max() < Q1_BAND + 0.2
    assert np.abs(traj.x[:, 2]).max() < 1.5  # far from upright
    assert np.abs(traj.x[:, 2]).max() > 0.3  # and link 2 swings
    data = recording(traj)
    assert data.shape == (traj.t.size, 4)
    assert np.array_equal(data[:, 1:3], traj.y) and np.array_equal(data[:, 3], traj.applied)


def test_the_excitation_stops_for_good_once_the_arm_leaves_its_band() -> None:
    class Strong(Excitation):
        def signal(self, t: float) -> float:
            return 10.0

    e = Strong()
    assert e.update(0.0, np.array([-math.pi / 2, 0.0, 0.0, 0.0])) == VOLTAGE_LIMIT
    assert e.update(0.1, np.array([-math.pi / 2 + Q1_BAND + 0.01, 0.0, 0.0, 0.0])) == 0.0
    assert e.update(0.2, np.array([-math.pi / 2, 0.0, 0.0, 0.0])) == 0.0
    assert e.stopped_at == 0.1


def test_a_recording_reads_back_bit_for_bit_and_a_bad_one_is_refused(tmp_path: Path) -> None:
    traj = excite(student_rig('ada', DEMO_SECRET), 'prbs', 2.0)
    path = write_recording(traj, tmp_path / 'prbs.csv')
    assert path.read_text().splitlines()[0] == 't,q1,q2,voltage'
    assert np.array_equal(read_recording(path), recording(traj))
    (tmp_path / 'bad.csv').write_text('t,q1,voltage\n0,1,2\n')
    with pytest.raises(ValueError, match=r"no column\(s\) \['q2'\]"):
        read_recording(tmp_path / 'bad.csv')
    with pytest.raises(ValueError, match="excitation 'sine': use one of chirp, prbs, steps"):
        excitation_spec('sine')
