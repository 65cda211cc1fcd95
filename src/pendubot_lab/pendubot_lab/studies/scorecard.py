"""A scorecard of a balance law beside the thesis laws: thesis experiment, robustness, score.

The law is named by a spec, the controller's integrator mode (`SupervisorSettings`), passed
on unchanged. It runs beside the thesis laws (`THESIS_LAWS`: linear, integral, conditional
with mu 0.25 and 0.15) on the same seeds, in-process:

- the thesis experiment: each law's case under the -1.6 V disturbance (the law's is
  `experiment.law_case`) as an ensemble of ``runs`` members (`ensemble.perturbed`, as the
  experiment runs them), ``duration`` s each; per run the metrics of `METRICS` after the
  catch (`run_metrics`) and the composite score (`run_score`);
- the robustness conditions of `robustness.CRITERIA` (energy swing-up, -1.6 V), each
  level ``robustness_runs`` runs of ``robustness_duration`` s (`robustness.run_benchmark`).

The composite score of a run is the double_pendulum benchmark's (v2),
``success * (1 - mean_i tanh(pi w_i c_i / n_i))`` over `SCORE_TERMS` (`metrics.composite_score`):
success is 1 for a run caught and in balance to the end, else 0 (score 0); c_i is a
cost of the run, divided by its balance time (end - catch) where the term says so (an
integral becomes a mean, so the score depends less on ``duration``); n_i is the cost at
which the term nearly saturates (tanh(pi) = 0.996; at n_i / 4 the term is 0.66); a cost
that is unbounded (never within 2 deg) counts 1. The robustness score is the benchmark's:
the mean over the criteria of the success fraction.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from pendubot_controller.supervisor import BALANCE, PHASES
from pendubot_lab.loop.closed_loop import Trajectory
from pendubot_lab.loop.ensemble import distribution, map_runs
from pendubot_lab.loop.progress_bar import ProgressBar
from pendubot_lab.studies.experiment import (
    THESIS_CASES,
    Case,
    case_metrics,
    law_case,
    run_in_process,
)
from pendubot_lab.studies.experiment_runs import CaseEnsemble, RunOutcome, members, outcome_of
from pendubot_lab.studies.metrics import composite_score, effort_metrics, score_terms
from pendubot_lab.studies.robustness import CRITERIA, Criterion, LawSetting, run_benchmark
from pendubot_model.run_defaults import sample_period_ns

_CASES = {c.key: c for c in THESIS_CASES}
#: The thesis laws by scorecard name: their experiment case (thesis disturbance).
THESIS_LAWS: dict[str, Case] = {
    'linear': _CASES['linear_dist'], 'integral': _CASES['integral'],
    'conditional_mu0.25': _CASES['conditional_mu0.25'],
    'conditional_mu0.15': _CASES['conditional_mu0.15']}
#: Metric key -> what it is (thesis experiment, one run; after the catch; q1 about its
#: target; V the command).
METRICS = {
    'success': 'caught and in balance to the end: 1, else 0',
    'catch_s': 'time of the catch [s]',
    'e_ss_deg': '|steady-state error| of q1, its mean over the last 5 s [deg]',
    'iae_rad_s': 'integral of |q1 error| dt [rad s]',
    'peak_deg': 'peak |q1 error| [deg]',
    'within_2deg_s': 'time after the catch from which q1 stays within 2 deg of the target '
                     '[s] (undefined if never)',
    'voltage_rms_v': 'V rms [V]',
    'voltage_peak_v': 'max |V| [V]',
    'voltage_abs_integral_v_s': 'integral of |V| dt [V s]',
    'voltage_smoothness_v': 'std of the sample-to-sample change of V [V]',
    'velocity_cost_rad2_s': 'integral of qdot^T qdot dt, both joints [rad^2/s]',
    'score': 'the composite score (see SCORE_TERMS)',
}


@dataclass(frozen=True)
class Term:
    """One cost of the composite score: the metric, its normaliser n (in the metric's
    unit, per second of balance if ``per_second``) and weight w."""

    metric: str
    normaliser: float
    unit: str
    per_second: bool = False
    weight: float = 1.0


#: The costs of the score and their normalisers: each n is about where a law is as bad as
#: it gets on that cost (the linear law's 41 deg offset, its 0.7 rad mean error; a peak of
#: 90 deg; 2 deg reached after two minutes; a mean |V| at the amplifier's 10 V limit; a
#: command that jumps by 1 V a sample; qdot^T qdot of 1 rad^2/s^2 on average), so that the
#: thesis laws spread between 0 and 1 on each (docs/scorecard.md).
SCORE_TERMS = (
    Term('e_ss_deg', 20.0, 'deg'),
    Term('iae_rad_s', 1.0, 'rad (mean abs q1 error)', per_second=True),
    Term('peak_deg', 90.0, 'deg'),
    Term('within_2deg_s', 120.0, 's'),
    Term('voltage_abs_integral_v_s', 10.0, 'V (mean abs V)', per_second=True),
    Term('voltage_smoothness_v', 1.0, 'V'),
    Term('velocity_cost_rad2_s', 1.0, 'rad^2/s^2 (mean qdot^T qdot)', per_second=True),
)


def law_name(spec: str) -> str:
    """The scorecard's name of the law ``spec``: the spec, or ``'<spec> (--law)'`` where a
    thesis law has that name."""
    return spec if spec not in THESIS_LAWS else f'{spec} (--law)'


def term_costs(m: dict[str, float | None], balance_s: float) -> list[float | None]:
    """The costs c_i of `SCORE_TERMS` of one run's metrics ``m``; balance_s: end - catch."""
    def cost(term: Term) -> float | None:
        value = m[term.metric]
        return value / balance_s if value is not None and term.per_second else value
    return [cost(term) for term in SCORE_TERMS]


def run_score(m: dict[str, float | None], balance_s: float) -> tuple[float, list[float]]:
    """(score, its terms) of one run's metrics; score 0 and every term 1 if it failed."""
    if not m['success']:
        return 0.0, [1.0] * len(SCORE_TERMS)
    costs = term_costs(m, balance_s)
    normalisers = [t.normaliser for t in SCORE_TERMS]
    weights = [t.weight for t in SCORE_TERMS]
    return (composite_score(costs, normalisers, weights),
            score_terms(costs, normalisers, weights))


def run_metrics(case: Case, traj: Trajectory) -> dict[str, Any]:
    """`METRICS` of one run (None where undefined), and ``terms``: the score's terms."""
    catch = traj.catch_time()
    m = case_metrics(case, traj)
    effort = effort_metrics(traj.t, traj.voltage, traj.x[:, (1, 3)], catch)
    success = catch is not None and bool(
        np.all(traj.phase[traj.t >= catch] == PHASES.index(BALANCE)))
    out: dict[str, Any] = {
        'success': float(success), 'catch_s': catch,
        'e_ss_deg': None if catch is None else abs(cast(float, m['q1_ss_error_deg'])),
        'iae_rad_s': m['q1_iae_rad_s'], 'peak_deg': m['q1_peak_deg'],
        'within_2deg_s': m['q1_reach_s'], 'voltage_rms_v': m['voltage_rms_v'],
        'voltage_peak_v': m['voltage_peak_v'], **effort}
    balance_s = 0.0 if catch is None else float(traj.t[-1] - catch)
    out['score'], out['terms'] = run_score(out, balance_s) if balance_s > 0 else (
        0.0, [1.0] * len(SCORE_TERMS))
    return out


@dataclass
class ScoredRun:
    """One ensemble member: its outcome (angles, command, catch; for the figures) and
    `run_metrics`."""

    outcome: RunOutcome
    metrics: dict[str, Any]


def score_member(job: tuple[Case, float]) -> ScoredRun:
    """One ensemble member in-process, scored: job = (case, duration [s]). Runs on any
    worker; only the angles and the command come back, not the trajectory."""
    case, duration = job
    traj = run_in_process(case, duration)
    return ScoredRun(replace(outcome_of(case, traj), trajectory=None), run_metrics(case, traj))


@dataclass
class Scorecard:
    """What `run_scorecard` found. spec: the law's; name: its scorecard name; cases: law
    name -> case (the thesis laws first); ensembles, runs: per law its `CaseEnsemble` and
    per run `run_metrics`; robustness: `robustness.run_benchmark`'s results (empty if not
    run); settings: the run's sizes."""

    spec: str
    name: str
    cases: dict[str, Case]
    ensembles: dict[str, CaseEnsemble]
    runs: dict[str, list[dict[str, Any]]]
    robustness: dict[str, dict[str, list[dict[str, Any]]]]
    settings: dict[str, Any]

    def law_statistics(self) -> dict[str, dict[str, dict[str, Any]]]:
        """laws[name][metric] = `distribution` over the runs, per `METRICS` key."""
        return {name: {key: distribution([r[key] for r in runs]) for key in METRICS}
                for name, runs in self.runs.items()}

    def term_medians(self) -> dict[str, dict[str, float]]:
        """score_terms[name][metric] = the median over the runs of that term of the score."""
        return {name: {t.metric: float(np.median([r['terms'][i] for r in runs]))
                       for i, t in enumerate(SCORE_TERMS)} for name, runs in self.runs.items()}

    def robustness_success(self) -> dict[str, dict[str, float]]:
        """robustness[name][criterion] = the success fraction over every level and run
        (empty without robustness runs)."""
        if not self.robustness:
            return {}
        return {name: {key: float(np.mean([r['success_rate'] for r in by_law[name]]))
                       for key, by_law in self.robustness.items()} for name in self.cases}

    def robustness_scores(self) -> dict[str, float]:
        """The mean over the criteria of the success fraction, per law."""
        return {name: float(np.mean(list(by_criterion.values())))
                for name, by_criterion in self.robustness_success().items()}

    def ranking(self) -> list[str]:
        """The law names by median score, best first (ties: the order of ``cases``)."""
        medians = {n: s['score']['median'] for n, s in self.law_statistics().items()}
        return sorted(self.cases, key=lambda n: -(medians[n] or 0.0))

    def as_json(self) -> dict[str, Any]:
        """The layout of scorecard.json (docs/scorecard.md)."""
        return {
            'law': {'spec': self.spec, 'name': self.name},
            'settings': self.settings,
            'cases': {n: {'label': c.label, 'integrator_mode': c.mode, 'mu': c.mu,
                          'disturbance_v': c.disturbance} for n, c in self.cases.items()},
            'metrics': METRICS,
            'score': {'formula': 'success * (1 - mean_i tanh(pi w_i c_i / n_i))',
                      'terms': [{'metric': t.metric, 'normaliser': t.normaliser,
                                 'unit': t.unit, 'per_second_of_balance': t.per_second,
                                 'weight': t.weight} for t in SCORE_TERMS]},
            'ranking': self.ranking(),
            'laws': self.law_statistics(),
            'score_terms': self.term_medians(),
            'robustness': self.robustness_success(),
            'robustness_score': self.robustness_scores(),
            'robustness_levels': {
                name: {key: [{'level': r['level'], 'runs': r['runs'],
                              'success_rate': r['success_rate'], 'e_ss_deg': r['e_ss_deg'],
                              'iae_rad_s': r['iae_rad_s']} for r in by_law[name]]
                       for key, by_law in self.robustness.items()}
                for name in (self.cases if self.robustness else ())},
        }


def run_scorecard(spec: str, duration: float = 60.0, runs: int = 16,
                  robustness_runs: int = 4, robustness_duration: float = 20.0,
                  criteria: Sequence[Criterion] = CRITERIA,
                  executor: Executor | None = None) -> Scorecard:
    """Score the law ``spec`` beside `THESIS_LAWS` (see the module docstring); every run
    goes through ``executor`` (in this process if None), with a progress bar. No
    robustness runs if ``criteria`` is empty."""
    name = law_name(spec)
    cases = {**THESIS_LAWS, name: law_case(spec)}
    jobs = [(m, duration) for case in cases.values() for m in members(case, runs)]
    bar = ProgressBar(len(jobs), duration)
    bar.start('thesis experiment')
    scored = map_runs(score_member, jobs, executor, lambda _d, _n: bar.finish_one())
    ensembles, per_run = {}, {}
    for i, (law, case) in enumerate(cases.items()):
        mine = scored[i * runs:(i + 1) * runs]
        t = np.arange(len(mine[0].outcome.voltage)) * sample_period_ns(case.rate) * 1e-9
        ensembles[law] = CaseEnsemble(case, t, [s.outcome for s in mine])
        per_run[law] = [s.metrics for s in mine]
    robustness: dict[str, dict[str, list[dict[str, Any]]]] = {}
    if criteria:
        settings: dict[str, LawSetting] = {n: (c.mode, c.mu) for n, c in cases.items()}
        total = sum(len(c.levels) for c in criteria) * len(cases) * robustness_runs
        rbar = ProgressBar(total, robustness_duration)
        rbar.start('robustness')
        robustness = run_benchmark(tuple(criteria), tuple(cases), robustness_runs,
                                   robustness_duration, executor,
                                   lambda _d, _n: rbar.finish_one(), settings)
    return Scorecard(spec, name, cases, ensembles, per_run, robustness, {
        'runs': runs, 'duration_s': duration, 'robustness_runs': robustness_runs,
        'robustness_duration_s': robustness_duration,
        'criteria': [c.key for c in criteria]})
