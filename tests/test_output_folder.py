"""What a study says it wrote: the files of this run by case, the figures it drew or why
not, and what an earlier run left in the same folder (`pendubot_lab.studies.output_folder`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pendubot_lab.studies.experiment import FIGURES
from pendubot_lab.studies.output_folder import (
    Changes,
    Snapshot,
    by_case,
    figure_report,
    figures_not_drawn,
    report_lines,
)
from pendubot_lab.tools import experiment as experiment_tool


def test_a_snapshot_tells_written_from_left(tmp_path: Path) -> None:
    (tmp_path / 'old.csv').write_text('a')
    (tmp_path / 'kept.csv').write_text('b')
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'x.mcap').write_text('c')
    snapshot = Snapshot.take(tmp_path)
    (tmp_path / 'old.csv').write_text('a2')
    (tmp_path / 'new.md').write_text('d')
    changes = snapshot.changes()
    assert changes.written == ('new.md', 'old.csv')
    assert changes.left == ('bag/', 'kept.csv')
    (tmp_path / 'bag' / 'y.mcap').write_text('e')
    assert 'bag/' in snapshot.changes().written


def test_a_folder_that_does_not_exist_yet_has_nothing_left(tmp_path: Path) -> None:
    snapshot = Snapshot.take(tmp_path / 'new')
    (tmp_path / 'new').mkdir()
    (tmp_path / 'new' / 'metrics.md').write_text('x')
    assert snapshot.changes() == Changes(('metrics.md',), ())


def test_a_figure_needs_every_one_of_its_cases() -> None:
    missing = figures_not_drawn(FIGURES, ['linear', 'integral'])
    assert missing == {'fig_4_3': ['linear_dist'],
                       'fig_4_4': ['conditional_mu0.25', 'conditional_mu0.15'],
                       'fig_4_5': ['conditional_mu0.25', 'conditional_mu0.15']}
    every = [k for needed, _, _ in FIGURES.values() for k in needed]
    assert figures_not_drawn(FIGURES, every + ['law_x']) == {}


def test_no_figure_is_said_with_the_reason() -> None:
    said = figure_report(['linear.csv'], {'fig_4_3': ['linear_dist']})
    assert said.startswith('no figure')
    assert 'fig_4_3.png needs linear_dist' in said
    assert figure_report(['fig_4_3.png', 'metrics.md'], {}) == 'figures fig_4_3.png'


def test_files_are_told_per_case_and_a_longer_key_wins() -> None:
    others, per_case = by_case(['linear.csv', 'linear_dist.csv', 'linear_dist/',
                                'metrics.md'], ['linear', 'linear_dist'])
    assert others == ['metrics.md']
    assert per_case == ['<case>.csv for linear', '<case>.csv, <case>/ for linear_dist']


def test_the_report_names_what_an_earlier_run_left() -> None:
    changes = Changes(('linear.csv', 'metrics.md'), ('fig_4_3.png', 'law_x.csv',
                                                     'law_x_ensemble.npz',
                                                     'linear_ensemble.npz'))
    lines = report_lines('out/e', changes, ['linear'], inputs=['linear_ensemble.npz'])
    assert lines == ['wrote out/e: metrics.md; <case>.csv for linear',
                     '  left as they were (not from this run): fig_4_3.png; <case>.csv, '
                     '<case>_ensemble.npz for law_x']


@pytest.mark.graph
def test_the_experiment_says_which_figures_it_wrote_and_what_it_left(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """As a user reads it: every figure after a full run; after a run of two cases into the
    same folder, no figure and why, and the files of the first run named as left over."""
    common = ['--in-process', '--runs', '1', '--duration', '3', '--workers', '1',
              '--output', str(tmp_path)]
    assert experiment_tool.main(common + ['--law', 'integral']) == 0
    said = capsys.readouterr().out
    assert '  and figures fig_4_3.png, fig_4_4.png, fig_4_5.png\n' in said
    assert 'left as they were' not in said
    assert experiment_tool.main(common + ['--cases', 'linear,integral']) == 0
    said = capsys.readouterr().out
    assert (f'wrote {tmp_path}: metrics.json, metrics.md; <case>.csv, <case>_ensemble.npz for '
            'linear, integral\n') in said
    assert ('  and no figure (a figure needs all its cases: fig_4_3.png needs linear_dist; '
            'fig_4_4.png needs conditional_mu0.25, conditional_mu0.15; fig_4_5.png needs '
            'conditional_mu0.25, conditional_mu0.15)\n') in said
    assert ('  left as they were (not from this run): fig_4_3.png, fig_4_4.png, fig_4_5.png; '
            '<case>.csv, <case>_ensemble.npz for conditional_mu0.15, conditional_mu0.25, '
            'law_integral, linear_dist\n') in said
    assert experiment_tool.main(common + ['--cases', 'linear,integral', '--replot']) == 0
    said = capsys.readouterr().out
    assert f'wrote {tmp_path}: metrics.json, metrics.md\n' in said
    assert ('  left as they were (not from this run): fig_4_3.png, fig_4_4.png, fig_4_5.png; '
            '<case>.csv, <case>_ensemble.npz for conditional_mu0.15, conditional_mu0.25, '
            'law_integral, linear_dist\n') in said  # the saved runs of the two it read are not
