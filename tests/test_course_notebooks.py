"""The course's notebooks (docs/course/*.ipynb) run top to bottom in the project's
environment, on the venv's kernel, each within its time, and show the check's verdict."""

from __future__ import annotations

from pathlib import Path

import pytest

from testkit.notebooks import cell_text, run_notebook

pytestmark = pytest.mark.graph  # a kernel is a process

COURSE = Path(__file__).resolve().parents[1] / 'docs' / 'course'
#: notebook -> the criteria its check prints.
NOTEBOOKS = {
    'balance': ('balanced', 'e_ss'),
    'integral': ('balanced', 'e_ss', 'iae'),
    'conditional': ('own integrator', 'follows the built-in law', 'balanced', 'e_ss'),
}


@pytest.mark.parametrize('name', sorted(NOTEBOOKS))
def test_the_notebook_runs_top_to_bottom_and_checks_the_law(name: str) -> None:
    text = cell_text(run_notebook(COURSE / f'{name}.ipynb', timeout=120))
    assert 'ada: target q1 = 1.6343 rad (93.64 deg)' in text
    for criterion in NOTEBOOKS[name]:
        assert f'\n{criterion}: ' in f'\n{text}', (criterion, text[-2000:])
    assert f'{name} PASS' in text or f'{name} FAIL' in text, text[-2000:]
