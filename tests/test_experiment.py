"""The experiment runner: its files, graph equals in-process, and what the emulator shows of
the thesis's claims (docs/design.md)."""

from __future__ import annotations

from dataclasses import replace
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pendubot_lab.recording.reading import read_csv, write_csv
from pendubot_lab.studies import experiment_runs
from pendubot_lab.studies.case_recording import commands_applied, run_on_graph
from pendubot_lab.studies.experiment import (
    FIGURES,
    THESIS_CASES,
    case_metrics,
    law_case,
    parse_sweep,
    run_in_process,
    table_from_trajectory,
    trajectory_from_table,
)
from pendubot_lab.studies.experiment_runs import (
    CaseEnsemble,
    graph_members,
    graph_note,
    outcome_of,
    run_experiment,
    run_sweep,
)
from pendubot_lab.tools import experiment as experiment_tool

from testkit.core import thesis_ensemble
from testkit.rig import domain_id

CASES = {c.key: c for c in THESIS_CASES}


@pytest.fixture(scope='module')
def runs() -> dict:
    """Every thesis case as an ensemble, in-process, 60 s: long enough for the slow
    conditional decay."""
    return thesis_ensemble()


@pytest.fixture(scope='module')
def metrics(runs: dict) -> dict:
    """Per case, the median of each metric over the ensemble (the claims are about the
    distribution: one run of a quantised loop is one draw)."""
    out = {}
    for key, trajs in runs.items():
        members = [replace(CASES[key], run=i) for i in range(len(trajs))]
        ensemble = CaseEnsemble(CASES[key], trajs[0].t,
                                [outcome_of(m, t) for m, t in zip(members, trajs,
                                                                  strict=True)])
        out[key] = {name: (d['median'] if isinstance(d, dict) else d)
                    for name, d in ensemble.statistics().items()}
    return out


# ------------------------------------------------------------------------ the runner
def test_in_process_runner_writes_every_file(tmp_path: Path) -> None:
    results = run_experiment(tmp_path, duration=2.0, graph_runs=0, runs=3)
    names = {p.name for p in tmp_path.iterdir()}
    assert {f'{stem}.png' for stem in FIGURES} <= names
    assert {'metrics.md', 'metrics.json'} <= names
    assert {f'{key}.csv' for key in CASES} <= names
    assert {f'{key}_ensemble.npz' for key in CASES} <= names
    stored = json.loads((tmp_path / 'metrics.json').read_text())
    assert stored['cases'].keys() == {c.label for c in THESIS_CASES}
    for stats in stored['cases'].values():
        assert stats['runs'] == 3
        assert len(stats['q1_ss_error_rad']['values']) == 3
        assert {'median', 'p5', 'p95', 'min', 'max'} <= stats['q1_iae_rad_s'].keys()
    assert list(results) == list(CASES)
    text = (tmp_path / 'metrics.md').read_text()
    assert all(c.label in text for c in THESIS_CASES) and '## Definitions' in text


@pytest.mark.slow
@pytest.mark.graph
def test_graph_runner_records_and_equals_in_process(tmp_path: Path) -> None:
    """Two cases, run 0 of each on the graph and run 1 in-process (2 s each): MCAP + CSV +
    figures written; the trajectory and every metric from the recording equal those of the
    in-process loop; metrics.md says which runs came from the graph."""
    cases = [CASES['linear_dist'], CASES['conditional_mu0.15']]
    results = run_experiment(tmp_path, duration=2.0, cases=cases, runs=2,
                             domain_id=domain_id())
    assert 'run 0 from the lockstep graph' in (tmp_path / 'metrics.md').read_text()
    assert not (tmp_path / f'{cases[0].key}_run1').exists()  # run 1 ran in-process only
    for case in cases:
        bag = tmp_path / case.key  # a rosbag2 bag directory
        assert (bag / 'metadata.yaml').is_file() and (bag / f'{case.key}_0.mcap').stat().st_size
        table = read_csv(tmp_path / f'{case.key}.csv')  # the CSV next to the bag
        recorded = trajectory_from_table(table)
        assert len(recorded.t) == 1001
        ref = run_in_process(case, 2.0)
        np.testing.assert_array_equal(recorded.t, ref.t)
        assert np.max(np.abs(recorded.x - ref.x)) <= 1e-9
        np.testing.assert_array_equal(recorded.voltage, ref.voltage)
        np.testing.assert_array_equal(recorded.phase, ref.phase)
        seen = ~np.isnan(recorded.xhat[:, 0])  # joint_states the recorder may have missed
        assert seen.mean() > 0.5
        assert np.max(np.abs(recorded.xhat[seen] - ref.xhat[seen])) <= 1e-9
        assert commands_applied(recorded)
        expected = case_metrics(case, ref)
        assert results[case.key]['runs'] == 2
        for key, stats in results[case.key].items():
            if key == 'runs':
                continue
            value = stats['values'][0]  # run 0's, the recorded run
            if expected[key] is None or (isinstance(expected[key], float)
                                         and math.isnan(expected[key])):
                assert value is None, key
            else:
                assert value == pytest.approx(expected[key], rel=1e-9, abs=1e-12), key
    assert (tmp_path / 'fig_4_3.png').exists() is False  # needs all of its three cases


@pytest.mark.graph
def test_a_perturbed_ensemble_member_on_the_graph_equals_in_process(tmp_path: Path) -> None:
    """Run 3 of an ensemble (start and encoder zero moved) through the sim's parameters."""
    member = replace(CASES['integral'], run=3)
    recorded = run_on_graph(member, 2.0, tmp_path / 'm.mcap', domain_id())
    ref = run_in_process(member, 2.0)
    assert ref.digest() != run_in_process(CASES['integral'], 2.0).digest()
    seen = ~np.isnan(recorded.y[:, 0])  # encoders the recorder may have missed (load)
    assert seen.mean() > 0.5
    np.testing.assert_array_equal(recorded.y[seen], ref.y[seen])
    np.testing.assert_array_equal(recorded.voltage, ref.voltage)
    assert np.max(np.abs(recorded.x - ref.x)) <= 1e-9


def test_a_graph_run_that_differs_from_its_twin_fails_the_experiment(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check itself, without ROS: a 'graph run' that is another member's trajectory."""
    def other_member(member, duration, *_args, **_kw):
        return run_in_process(replace(member, run=member.run + 1), duration)
    monkeypatch.setattr(experiment_runs, 'run_on_graph', other_member)
    with pytest.raises(RuntimeError, match='differs from its in-process twin'):
        run_experiment(tmp_path, duration=1.0, cases=[CASES['integral']], runs=2)
    assert graph_note(16, 1) == ('run 0 from the lockstep graph (recorded, digest equal to '
                                 'the in-process twin), runs 1-15 in-process')
    assert graph_members(16, 'all') == 16 and graph_members(2, 5) == 2
    with pytest.raises(ValueError):
        graph_members(16, -1)


@pytest.mark.graph
def test_a_law_by_its_spec_is_one_more_case_in_the_figures_and_metrics(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``experiment --law conditional``: the spec reaches the controller unchanged, so the
    extra case runs the very bits of the thesis case with the same settings."""
    drawn: dict[str, list[str]] = {}

    def plot_cases(path, bands, *_args):
        drawn[Path(path).stem] = [b.label for b in bands]
    monkeypatch.setattr(experiment_runs, 'plot_cases', plot_cases)
    law = law_case('conditional')
    assert (law.key, law.mode, law.disturbance) == ('law_conditional', 'conditional', -1.6)
    assert law_case('my_pkg/laws.py:Lqr').key == 'law_my_pkg_laws.py_Lqr'
    assert experiment_tool.main(['--law', 'conditional', '--in-process', '--runs', '2',
                                 '--duration', '2', '--workers', '1',
                                 '--output', str(tmp_path)]) == 0
    assert set(drawn) == set(FIGURES)
    for stem, (keys, _, _) in FIGURES.items():
        assert drawn[stem] == [CASES[k].label for k in keys] + [law.label]
    stored = json.loads((tmp_path / 'metrics.json').read_text())['cases']
    assert list(stored) == [c.label for c in THESIS_CASES] + [law.label]
    assert stored[law.label] == stored[CASES['conditional_mu0.25'].label]
    assert {'law_conditional.csv', 'law_conditional_ensemble.npz'} <= {
        p.name for p in tmp_path.iterdir()}


def test_csv_of_an_in_process_run_round_trips(tmp_path: Path) -> None:
    traj = run_in_process(CASES['conditional_mu0.25'], 1.5)
    write_csv(table_from_trajectory(traj), tmp_path / 'c.csv')
    back = trajectory_from_table(read_csv(tmp_path / 'c.csv'))
    for name in ('t', 'x', 'y', 'xhat', 'voltage', 'applied', 'u_law', 'phase'):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    np.testing.assert_array_equal(np.isnan(back.sigma), np.isnan(traj.sigma))


def test_sweep_writes_plot_and_table(tmp_path: Path) -> None:
    name, values = parse_sweep('mu=0.15,0.25')
    results = run_sweep(name, values, tmp_path, duration=3.0, graph_runs=0, runs=2)
    assert len(results) == 2 and all(r['runs'] == 2 for r in results)
    assert {'sweep_mu.png', 'sweep_mu.md', 'sweep_mu.json'} <= {p.name for p in
                                                               tmp_path.iterdir()}
    with pytest.raises(ValueError):
        parse_sweep('kp=1,2')
    with pytest.raises(ValueError):
        parse_sweep('mu=')


# ------------------------------------------------------------- the thesis's claims
@pytest.mark.slow
@pytest.mark.graph
def test_every_case_is_caught_once_and_stays_up(runs: dict) -> None:
    for key, trajs in runs.items():
        for traj in trajs:
            assert traj.catch_time() is not None and traj.catch_time() < 1.0, key
            caught = traj.phase[np.searchsorted(traj.t, traj.catch_time()):]
            assert np.all(caught == 1), f'{key} left the balance phase'


@pytest.mark.slow
@pytest.mark.graph
def test_linear_control_leaves_a_steady_state_error_under_the_disturbance(metrics) -> None:
    assert abs(metrics['linear']['q1_ss_error_rad']) < 0.01
    assert metrics['linear_dist']['q1_ss_error_rad'] == pytest.approx(0.72, abs=0.02)
    assert metrics['linear_dist']['q2_ss_error_rad'] == pytest.approx(-0.72, abs=0.02)
    assert metrics['linear_dist']['q1_reach_s'] is None


@pytest.mark.slow
@pytest.mark.graph
def test_integral_action_removes_the_offset(metrics) -> None:
    m = metrics['integral']
    assert abs(m['q1_ss_error_rad']) < 2 * math.tau / 1250  # within two encoder counts
    assert abs(m['q2_ss_error_rad']) < 2 * math.tau / 1250
    assert m['q1_reach_s'] is not None and m['q1_reach_s'] < 2.0


@pytest.mark.slow
@pytest.mark.graph
def test_integral_action_is_more_oscillatory_than_linear(metrics) -> None:
    """Holds in the emulator as a persistent ~3 Hz ringing under quantised feedback (more
    crossings of the final value), not as a larger overshoot."""
    assert metrics['integral']['q1_oscillations'] > 2 * metrics['linear']['q1_oscillations']
    assert metrics['integral']['voltage_rms_v'] > metrics['linear']['voltage_rms_v']


@pytest.mark.slow
@pytest.mark.graph
def test_conditional_mu_025_offset_decays_slowly_towards_zero(runs: dict) -> None:
    def mean_at(traj, t: float) -> float:
        e = traj.x[:, 0] - CASES['conditional_mu0.25'].target()[0]
        return float(np.mean(e[(traj.t > t - 1.0) & (traj.t <= t)]))

    taus, lates = [], []
    for traj in runs['conditional_mu0.25']:
        early, mid, late = mean_at(traj, 10.0), mean_at(traj, 25.0), mean_at(traj, 45.0)
        assert early > mid > late > 0.0
        taus.append(15.0 / math.log(early / mid))  # 10 s to 25 s, well above the wander
        lates.append(late)
    assert 9.0 < np.median(taus) < 16.0
    assert np.median(lates) < 0.06


@pytest.mark.slow
@pytest.mark.graph
def test_smaller_mu_lowers_the_peak_and_iae_but_the_offset_stalls(metrics, runs) -> None:
    """The thesis: the transient improves as mu decreases. The emulator: mu = 0.15 has
    the lower peak and IAE, but with quantised encoders and the observer its offset stalls
    near 0.05 rad instead of decaying to zero (docs/design.md: reported as it is)."""
    m25, m15 = metrics['conditional_mu0.25'], metrics['conditional_mu0.15']
    peak = {k: np.median([np.max(t.x[:, 0]) for t in runs[k]])
            for k in ('conditional_mu0.25', 'conditional_mu0.15')}
    assert peak['conditional_mu0.15'] < peak['conditional_mu0.25'] - math.radians(3.0)
    assert m15['q1_iae_rad_s'] < m25['q1_iae_rad_s']
    assert m15['q1_ss_error_rad'] == pytest.approx(0.05, abs=0.02)
    assert m15['q1_ss_error_rad'] > m25['q1_ss_error_rad']


@pytest.mark.slow
@pytest.mark.graph
def test_conditional_transient_is_slower_than_traditional_integral(metrics) -> None:
    """Where the emulator disagrees with the thesis: the traditional integral controller
    (faster poles, higher gains) removes the offset in about a second, the conditional
    integrators take tens of seconds, so their IAE is far larger."""
    for key in ('conditional_mu0.25', 'conditional_mu0.15'):
        assert metrics[key]['q1_iae_rad_s'] > 10 * metrics['integral']['q1_iae_rad_s']
