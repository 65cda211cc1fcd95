"""The tables of results in the docs are those of the results files kept beside them:
docs/results/experiment_metrics.json is the `metrics.json` of the default
`scripts/experiment.py` run that drew docs/figures/fig_4_*.png, and docs/experiment.md shows
its two tables as `metrics.md` has them, every "(k/16 runs)" note included."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_lab.studies.figures import TABLE_Q1, TABLE_Q2, markdown_table

DOCS = Path(__file__).resolve().parents[1] / 'docs'
RESULTS = json.loads((DOCS / 'results' / 'experiment_metrics.json').read_text())
ROWS = list(RESULTS['cases'].items())


@pytest.mark.parametrize('columns', [TABLE_Q1, TABLE_Q2], ids=['q1', 'q2'])
def test_the_experiment_tables_are_those_of_the_results_file(columns) -> None:
    table = markdown_table(ROWS, columns)
    assert table in (DOCS / 'experiment.md').read_text(), (
        'docs/experiment.md does not show this table of docs/results/experiment_metrics.json:'
        f'\n{table}')


def test_the_results_file_is_the_default_experiment() -> None:
    assert [label for label, _ in ROWS] == [case.label for case in THESIS_CASES]
    assert all(stats['runs'] == 16 for _, stats in ROWS)
    assert RESULTS['source'].startswith('60 s of simulated time per run, 16 run(s) per case')
    assert 'run 0 from the lockstep graph' in RESULTS['source']


def test_a_metric_some_runs_lack_says_how_many_have_it() -> None:
    """The table says '(k/16 runs)' wherever the file has k < 16 values of a metric."""
    text = (DOCS / 'experiment.md').read_text()
    for label, stats in ROWS:
        for _, key, _ in (*TABLE_Q1, *TABLE_Q2):
            values = stats[key]['values']
            defined = sum(v is not None for v in values)
            if 0 < defined < len(values):
                assert any(line.startswith(f'| {label} |') and f'({defined}/16 runs)' in line
                           for line in text.splitlines()), f'{label}: {key} in {defined} runs'
