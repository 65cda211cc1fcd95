"""``lab grade`` on a roster of three: the key passes, the wrong answer fails on its
criterion, a submission that hangs is stopped at the time limit and graded as a fail with
that reason, and the bad rows (a bad student id, a row naming no submission) are refused
with the reason in grades.csv while the others are graded (docs/course/README.md)."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from pendubot_lab.course.student_rig import DEMO_SECRET

from testkit.processes import spawn, stop_group
from testkit.rig import REPO_ROOT

pytestmark = [pytest.mark.graph, pytest.mark.slow]

LAB = REPO_ROOT / 'scripts' / 'lab.py'
KEY = REPO_ROOT / 'examples' / 'course_key'
#: [s] the time limit of a check in this test: a key check of 4 runs takes well under it.
TIME_LIMIT = 90.0
HANGING_LAW = '''\
"""A law that never answers."""
import time

from pendubot_controller.law_api import BalanceLaw


class Hangs(BalanceLaw):
    def output(self, e):
        time.sleep(3600.0)
        return 0.0
'''


def key_submissions(student: str, folder: Path) -> dict[str, Path]:
    spec = importlib.util.spec_from_file_location('course_make_key', KEY / 'make_key.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.key_submissions(student, DEMO_SECRET, folder)


def test_grade_writes_the_expected_grades_and_refuses_the_bad_rows(tmp_path: Path) -> None:
    hand_ins = tmp_path / 'hand-ins'
    hand_ins.mkdir()
    shutil.copy(key_submissions('ada', tmp_path / 'ada')['balance'], hand_ins / 'ada.yaml')
    shutil.copy(key_submissions('bob', tmp_path / 'bob')['wrong_balance'],
                hand_ins / 'bob-v2.yaml')
    (hand_ins / 'cy.py').write_text(HANGING_LAW)
    roster = tmp_path / 'roster.csv'
    roster.write_text('student,submission\nada,\nbob,bob-v2.yaml\ncy,\n'
                      'not an id!,\ndan,\n')
    out = tmp_path / 'grades'
    proc = spawn([sys.executable, str(LAB), 'grade', 'balance', '--roster', str(roster),
                  '--submissions', str(hand_ins), '--output', str(out), '--workers', '2',
                  '--runs', '4', '--time-limit', str(TIME_LIMIT)],
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        stop_group(proc)
    assert proc.returncode == 0, stderr[-3000:]
    with (out / 'grades.csv').open(newline='') as f:
        rows = {row['student']: row for row in csv.DictReader(f)}
    assert list(rows) == ['ada', 'bob', 'cy', 'not an id!', 'dan']
    assert rows['ada']['grade'] == 'pass', rows['ada']
    assert rows['bob']['grade'] == 'fail' and 'e_ss' in rows['bob']['failing'].split(';')
    assert rows['cy']['grade'] == 'fail' and 'time limit of 90 s' in rows['cy']['reason']
    assert TIME_LIMIT <= float(rows['cy']['seconds']) < TIME_LIMIT + 30
    assert rows['not an id!']['grade'] == 'refused'
    assert "student id 'not an id!'" in rows['not an id!']['reason']
    assert rows['dan']['grade'] == 'refused' and 'names no submission' in rows['dan']['reason']
    for student in ('ada', 'bob'):
        assert (out / student / 'report.md').is_file()
    assert 'graded 5 rows: 1 pass, 2 fail, 0 error, 2 refused' in stdout
    assert 'grading balance' in stdout  # the progress bar
