"""The robustness benchmark: conditions, success, metrics, outputs (a small grid)."""

from __future__ import annotations

import json

import pytest

from pendubot_lab.studies.robustness import (
    CRITERIA,
    CRITERIA_BY_KEY,
    LAWS,
    Criterion,
    base_config,
    condition_config,
    run_benchmark,
    with_law,
    write_outputs,
)
from pendubot_lab.tools import robustness as robustness_tool


def test_the_criteria_are_the_benchmark_s_and_each_varies_a_rig_setting():
    assert [c.key for c in CRITERIA] == ['model', 'resolution', 'torque_noise', 'amplifier',
                                         'delay', 'perturbation']
    assert set(LAWS) == {'none', 'integral', 'conditional_mu0.25', 'conditional_mu0.15'}
    for c in CRITERIA:
        assert len(c.levels) == len(c.labels)
        config = condition_config(c, len(c.levels) - 1, 'integral', 1, 10.0)
        assert config.setting(c.field) == c.levels[-1]
        assert config.supervisor.disturbance_voltage == -1.6
        assert config.supervisor.swing_up_method == 'energy'
        config.true_rig()  # a valid rig


def test_a_small_grid_succeeds_and_writes_a_figure_and_a_table(tmp_path):
    delay = CRITERIA_BY_KEY['delay']
    small = Criterion(delay.key, delay.title, delay.field, delay.levels[:2], delay.labels[:2])
    results = run_benchmark((small,), ('integral', 'none'), runs=2, duration=10.0)
    for law in ('integral', 'none'):
        rows = results['delay'][law]
        assert [r['runs'] for r in rows] == [2, 2]
        assert all(r['success_rate'] == 1.0 for r in rows)
        assert all(len(r['e_ss_deg']['values']) == 2 for r in rows)
    # The linear law keeps an offset under -1.6 V, the integral law removes it.
    assert results['delay']['none'][0]['e_ss_deg']['median'] > 10.0
    assert results['delay']['integral'][0]['e_ss_deg']['median'] < 2.0
    paths = write_outputs(results, tmp_path)
    png = tmp_path / 'robustness_delay.png'
    assert png in paths and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert '| 1 | integral | 100% |' in (tmp_path / 'robustness.md').read_text()
    assert json.loads((tmp_path / 'robustness.json').read_text())['delay']['none']


@pytest.mark.graph
def test_a_law_by_its_spec_is_benchmarked_as_one_more_line(tmp_path, capsys):
    """``robustness --law integral``: a line of its own, the very numbers of the built-in
    law with the same settings (the spec reaches the controller unchanged)."""
    # A law by its spec runs with its own defaults: the conditional law's mu is 0.25.
    assert with_law('conditional') == ('conditional', {**LAWS, 'conditional': ('conditional',
                                                                              None)})
    mine = base_config('conditional', 7.0, with_law('conditional')[1]).supervisor
    assert mine.law_values() == base_config('conditional_mu0.25', 7.0).supervisor.law_values()
    assert with_law('integral')[0] == 'integral (--law)'
    assert robustness_tool.main(['--law', 'integral', '--laws', 'integral,none',
                                 '--criteria', 'delay', '--runs', '1', '--duration', '7',
                                 '--workers', '1', '--output', str(tmp_path)]) == 0
    stored = json.loads((tmp_path / 'robustness.json').read_text())['delay']
    assert list(stored) == ['integral', 'none', 'integral (--law)']
    assert stored['integral (--law)'] == stored['integral']
    assert stored['none'] != stored['integral']
    assert '| 0 | integral (--law) | 100% |' in (tmp_path / 'robustness.md').read_text()
    assert 'wrote' in capsys.readouterr().out
