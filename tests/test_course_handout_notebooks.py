"""The identify and swing-up notebooks of docs/course run top to bottom in the project's
environment and show what their handouts say: the data, the starter's submission and its
check, failing with its reasons (the fit and the swing-up are the student's)."""

from __future__ import annotations

from pathlib import Path

import pytest

from testkit.notebooks import cell_text, run_notebook

pytestmark = pytest.mark.graph

COURSE = Path(__file__).resolve().parents[1] / 'docs' / 'course'


def test_the_identify_notebook_runs_and_checks_the_starter_fit() -> None:
    text = cell_text(run_notebook(COURSE / 'identify.ipynb', timeout=120))
    for kind in ('chirp', 'prbs', 'steps'):
        assert f'{kind:6s} 20001 samples' in text
    assert 'FAIL' in text and 'viscous shoulder: 100 % error' in text


def test_the_swing_up_notebook_runs_and_checks_the_starter_swing_up() -> None:
    text = cell_text(run_notebook(COURSE / 'swing-up.ipynb', timeout=120))
    assert 'my_swing_up.py:MySwingUp' in text and 'your target: q1 = 93.6 deg' in text
    assert 'FAIL' in text and 'caught and balanced: 0 share of runs' in text
