"""The scorecard of a balance law: its files and their layout, the thesis laws beside it,
a score that ranks a law leaving an offset below the conditional integrator, and the same
numbers from the same seeds (a short run: 3 runs of 30 s, the delay criterion)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pendubot_lab.studies.experiment import run_in_process
from pendubot_lab.studies.robustness import CRITERIA_BY_KEY
from pendubot_lab.studies.scorecard import (
    METRICS,
    SCORE_TERMS,
    THESIS_LAWS,
    law_name,
    run_metrics,
    run_scorecard,
)
from pendubot_lab.studies.scorecard_report import write_scorecard
from pendubot_lab.tools import scorecard as scorecard_tool

SHORT = dict(duration=30.0, runs=3, robustness_runs=1, robustness_duration=8.0)
SHORT_ARGS = ['--runs', '3', '--duration', '30', '--robustness-runs', '1',
              '--robustness-duration', '8', '--criteria', 'delay']
PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def card_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The scorecard of ``none`` (linear feedback, by its spec), in this process."""
    out = tmp_path_factory.mktemp('scorecard')
    card = run_scorecard('none', criteria=(CRITERIA_BY_KEY['delay'],), **SHORT)
    write_scorecard(card, out)
    return out


@pytest.fixture(scope='module')
def card(card_dir: Path) -> dict:
    return json.loads((card_dir / 'scorecard.json').read_text())


def test_the_files_are_written(card_dir: Path) -> None:
    names = {p.name for p in card_dir.iterdir()}
    assert {'scorecard.json', 'scorecard.md', 'robustness.md', 'robustness.json'} <= names
    for stem in ('scorecard_q1', 'scorecard_q2', 'scorecard_score', 'robustness_delay'):
        assert (card_dir / f'{stem}.png').read_bytes()[:8] == PNG, stem
    text = (card_dir / 'scorecard.md').read_text()
    assert text.startswith('# Scorecard: `none` beside the thesis laws')
    for heading in ('## Ranking', '## Thesis experiment', '## The score', '## Robustness'):
        assert heading in text


def test_every_law_has_every_metric_as_a_distribution_over_its_runs(card: dict) -> None:
    assert list(card['laws']) == [*THESIS_LAWS, 'none']
    assert card['law'] == {'spec': 'none', 'name': 'none'}
    for name, metrics in card['laws'].items():
        assert list(metrics) == list(METRICS), name
        for key, d in metrics.items():
            assert {'median', 'p5', 'p95', 'min', 'max'} <= d.keys(), (name, key)
            assert len(d['values']) == 3, (name, key)
        assert metrics['success']['values'] == [1.0, 1.0, 1.0], name  # all caught, held
        assert 0.0 <= metrics['score']['p5'] <= metrics['score']['p95'] <= 1.0
    assert [t['metric'] for t in card['score']['terms']] == [t.metric for t in SCORE_TERMS]
    assert card['score']['formula'] == 'success * (1 - mean_i tanh(pi w_i c_i / n_i))'


def test_robustness_has_a_success_fraction_per_law_and_criterion(card: dict) -> None:
    assert set(card['robustness']) == set(card['laws'])
    for name, by_criterion in card['robustness'].items():
        assert list(by_criterion) == ['delay']
        assert 0.0 <= by_criterion['delay'] <= 1.0
        assert card['robustness_score'][name] == by_criterion['delay']
        levels = card['robustness_levels'][name]['delay']
        assert [r['level'] for r in levels] == list(CRITERIA_BY_KEY['delay'].labels)
        assert all({'median', 'p5', 'p95'} <= r['e_ss_deg'].keys() for r in levels)


def test_the_score_ranks_a_law_with_an_offset_below_the_conditional_integrator(
        card: dict) -> None:
    laws = card['laws']
    # none leaves the disturbance's 41 deg offset; the integrators remove (some of) it
    assert laws['none']['e_ss_deg']['median'] > 30.0
    assert laws['none']['score']['p95'] < laws['conditional_mu0.25']['score']['p5']
    assert laws['conditional_mu0.25']['score']['p95'] < laws['integral']['score']['p5']
    assert card['ranking'][0] == 'integral' and card['ranking'][-2:] in (
        ['linear', 'none'], ['none', 'linear'])
    # none is the linear law by its spec: the very same numbers, law by law
    assert laws['none'] == laws['linear']
    assert card['robustness']['none'] == card['robustness']['linear']


@pytest.mark.graph
def test_the_same_seeds_give_the_same_numbers_from_the_tool_and_a_pool(
        card: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert scorecard_tool.main(['--law', 'none', *SHORT_ARGS, '--workers', '2',
                                '--output', str(tmp_path)]) == 0
    again = json.loads((tmp_path / 'scorecard.json').read_text())
    assert again == card
    out = capsys.readouterr().out
    assert '## Ranking' in out and 'left' in out  # the table and the progress bar's ETA


@pytest.mark.graph
def test_a_law_named_as_a_thesis_law_gets_a_name_of_its_own(tmp_path: Path) -> None:
    assert law_name('conditional') == 'conditional'
    assert scorecard_tool.main(['--law', 'integral', '--runs', '1', '--duration', '7',
                                '--criteria', 'none', '--workers', '1',
                                '--output', str(tmp_path)]) == 0
    card = json.loads((tmp_path / 'scorecard.json').read_text())
    assert card['law'] == {'spec': 'integral', 'name': 'integral (--law)'}
    assert card['laws']['integral (--law)'] == card['laws']['integral']
    assert card['robustness'] == card['robustness_levels'] == card['robustness_score'] == {}
    assert not (tmp_path / 'robustness.json').exists()


def test_a_run_never_caught_scores_zero() -> None:
    case = THESIS_LAWS['integral']
    m = run_metrics(case, run_in_process(case, 0.3))  # the catch comes at 0.6 s
    assert (m['success'], m['catch_s'], m['e_ss_deg'], m['score']) == (0.0, None, None, 0.0)
    assert m['terms'] == [1.0] * len(SCORE_TERMS)
