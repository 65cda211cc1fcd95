"""The experiment's cases as ensembles: run them, keep them, report them.

Every case (and every value of a sweep) runs ``runs`` ensemble members (`Case.run`, see
`ensemble.perturbed`): in-process through a `concurrent.futures.Executor` (a local process
pool by default, a Dask cluster on request), or one after another on the lockstep graph.
Files in the output folder, per case key:

- ``<key>.csv`` (and, from the graph, the bag directory ``<key>/``): run 0, the
  unperturbed thesis run;
- ``<key>_ensemble.npz``: every run's true angles, command and catch time, from which the
  metrics and figures are redrawn (``--replot``);

and ``metrics.md`` / ``metrics.json`` (per case label: ``runs`` and, for every metric, its
`ensemble.distribution`), the figures 4.3-4.5 (median run with its p5-p95 band).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
import shutil

import numpy as np

from pendubot_lab.bag import csv_path_for
from pendubot_lab.closed_loop import Trajectory
from pendubot_lab.ensemble import distribution, map_runs, median_run
from pendubot_lab.experiment import (
    FIGURES,
    SWEEP_BASE,
    THESIS_CASES,
    Case,
    ProgressBar,
    missing_samples,
    run_in_process,
    run_on_graph,
    table_from_trajectory,
)
from pendubot_lab.figures import Band, plot_cases, plot_sweep, write_report
from pendubot_lab.isolation import claim_free_domain_id
from pendubot_lab.metrics import balance_metrics
from pendubot_lab.recording import write_csv

#: The metric that picks an ensemble's median run for the figures.
MEDIAN_BY = 'q1_iae_rad_s'


@dataclass
class RunOutcome:
    """What one ensemble member keeps: q (N, 2) true q1, q2 [rad]; voltage (N,) command
    [V]; catch [s] or None; digest of the whole trajectory; trajectory: run 0 only."""

    q: np.ndarray
    voltage: np.ndarray
    catch: float | None
    digest: str
    trajectory: Trajectory | None = None


def outcome_of(case: Case, traj: Trajectory) -> RunOutcome:
    """The `RunOutcome` of a run (the whole trajectory kept for run 0)."""
    return RunOutcome(traj.x[:, (0, 2)].copy(), traj.voltage.copy(), traj.catch_time(),
                      traj.digest(), traj if case.run == 0 else None)


def run_member(job: tuple[Case, float]) -> RunOutcome:
    """One ensemble member in-process: job = (case, duration [s]). Runs on any worker."""
    case, duration = job
    return outcome_of(case, run_in_process(case, duration))


@dataclass
class CaseEnsemble:
    """The runs of one case: t (N,) [s] common to all; outcomes in run order."""

    case: Case
    t: np.ndarray
    outcomes: list[RunOutcome]

    def metrics(self) -> list[dict]:
        """`balance_metrics` of each run."""
        target = self.case.target()
        return [balance_metrics(self.t, o.q[:, 0], o.q[:, 1], o.voltage, o.catch, target)
                for o in self.outcomes]

    def statistics(self) -> dict:
        """``{'runs': N, metric: distribution over the runs, ...}``."""
        per_run = self.metrics()
        return {'runs': len(per_run),
                **{key: distribution([m[key] for m in per_run]) for key in per_run[0]}}

    def band(self, joint: int, label: str) -> Band:
        """The median run's joint angle and the p5-p95 band over the runs, per sample."""
        m = self.median_index()
        q = np.stack([o.q[:, joint] for o in self.outcomes])
        low, high = np.percentile(q, (5.0, 95.0), axis=0)
        return Band(label, self.t, q[m], self.outcomes[m].catch, low, high, len(q))

    def median_index(self) -> int:
        return median_run([m[MEDIAN_BY] for m in self.metrics()])

    def save(self, path: Path) -> None:
        np.savez_compressed(path, t=self.t, q=np.stack([o.q for o in self.outcomes]),
                            voltage=np.stack([o.voltage for o in self.outcomes]),
                            catch=np.array([np.nan if o.catch is None else o.catch
                                            for o in self.outcomes]),
                            digest=np.array([o.digest for o in self.outcomes]))

    @classmethod
    def load(cls, case: Case, path: Path) -> CaseEnsemble:
        with np.load(path) as f:
            outcomes = [RunOutcome(q, v, None if np.isnan(c) else float(c), str(d))
                        for q, v, c, d in zip(f['q'], f['voltage'], f['catch'], f['digest'],
                                              strict=True)]
            return cls(case, f['t'], outcomes)


def members(case: Case, runs: int) -> list[Case]:
    """The ensemble members 0..runs-1 of a case."""
    if runs < 1:
        raise ValueError(f'runs must be at least 1, got {runs!r}')
    return [replace(case, run=i) for i in range(runs)]


def run_ensembles(cases: Sequence[Case], duration: float, runs: int, out_dir: Path | None,
                  in_process: bool = True, executor: Executor | None = None,
                  domain_id: int | None = None, csv: bool = True
                  ) -> dict[str, CaseEnsemble]:
    """Every case's ensemble; run 0's CSV (and from the graph its MCAP) in ``out_dir``.

    In-process, all runs of all cases go to ``executor`` at once (in this process if
    None); on the graph they run one after another, each in its own lockstep graph.
    """
    jobs = [m for case in cases for m in members(case, runs)]
    bar = ProgressBar(len(jobs), duration)
    if in_process:
        bar.start(f'{len(jobs)} runs')
        outcomes = map_runs(run_member, [(m, duration) for m in jobs], executor,
                            lambda done, _total: bar.finish_one())
    else:
        assert out_dir is not None, 'graph runs are recorded to out_dir'
        domain_id = claim_free_domain_id() if domain_id is None else domain_id
        outcomes = []
        for member in jobs:
            bar.start(f'{member.key} #{member.run}')
            stem = member.key if member.run == 0 else f'{member.key}_run{member.run}'
            path = out_dir / stem  # a bag directory
            traj = run_on_graph(member, duration, path, domain_id, bar.show,
                                log=out_dir / f'{member.key}.log')
            if member.run:  # keep run 0's recording; the ensemble file keeps the rest
                shutil.rmtree(path)
                csv_path_for(path).unlink(missing_ok=True)
            outcomes.append(outcome_of(member, traj))
            bar.finish_one()
    results: dict[str, CaseEnsemble] = {}
    for i, case in enumerate(cases):
        mine = outcomes[i * runs:(i + 1) * runs]
        t = mine[0].trajectory.t
        results[case.key] = CaseEnsemble(case, t, mine)
        if out_dir is not None:
            results[case.key].save(out_dir / f'{case.key}_ensemble.npz')
            if in_process and csv:
                write_csv(table_from_trajectory(mine[0].trajectory), out_dir / f'{case.key}.csv')
    return results


def run_experiment(out_dir: Path | str, duration: float = 60.0, in_process: bool = False,
                   cases: Sequence[Case] = THESIS_CASES, runs: int = 16, reuse: bool = False,
                   domain_id: int | None = None, executor: Executor | None = None
                   ) -> dict[str, dict]:
    """Run the thesis cases as ensembles; write figures and metrics; return the
    statistics per case key.

    reuse: run nothing, redraw from the ``_ensemble.npz`` files of an earlier run in
    ``out_dir``. domain_id: of the graph runs (default: a free one).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if reuse:
        ensembles = {c.key: CaseEnsemble.load(c, out_dir / f'{c.key}_ensemble.npz')
                     for c in cases}
        runs = len(next(iter(ensembles.values())).outcomes)
    else:
        ensembles = run_ensembles(cases, duration, runs, out_dir, in_process, executor,
                                  domain_id)
    by_key = {c.key: c for c in cases}
    for stem, (keys, joint, title) in FIGURES.items():
        if all(k in ensembles for k in keys):
            plot_cases(out_dir / f'{stem}.png',
                       [ensembles[k].band(joint, by_key[k].label) for k in keys], joint,
                       by_key[keys[0]].target()[joint], title)
    stats = {c.key: ensembles[c.key].statistics() for c in cases}
    source = (f"{'In-process loop (`simulate`)' if in_process else 'Lockstep graph, recorded'}"
              f', {duration:g} s of simulated time per run, {runs} run(s) per case (run 0 '
              'unperturbed, the others with the start and the encoder zero moved within one '
              'count); metrics of the true angles, median [p5, p95] over the runs.')
    missing = None
    if not in_process and not reuse:
        missing = {by_key[k].label: missing_samples(e.outcomes[0].trajectory)
                   for k, e in ensembles.items()}
    write_report(out_dir, [(by_key[k].label, s) for k, s in stats.items()],
                 'Metrics of the thesis experiment', source, missing=missing)
    return stats


def run_sweep(name: str, values: Sequence[float], out_dir: Path | str,
              duration: float = 60.0, graph: bool = False, base: Case = SWEEP_BASE,
              runs: int = 16, executor: Executor | None = None) -> list[dict]:
    """An ensemble of the base case for each value of ``name``; plot and table.

    Files: ``sweep_<name>.png/.md/.json`` (``sweep_<name>_<base key>`` for another base).
    Returns the statistics per value.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = [replace(base, key=f'{base.key}_{name}_{v:g}', label=f'{name} = {v:g}', **{name: v})
             for v in values]
    ensembles = run_ensembles(cases, duration, runs, out_dir, in_process=not graph,
                              executor=executor, csv=False)
    stats = [ensembles[c.key].statistics() for c in cases]
    stem = f'sweep_{name}' + ('' if base == SWEEP_BASE else f'_{base.key}')
    plot_sweep(out_dir / f'{stem}.png', name, list(values), stats, base.label)
    source = (f"Sweep of {name} around '{base.label}', "
              f"{'lockstep graph' if graph else 'in-process loop'}, {duration:g} s each, "
              f'{runs} run(s) per value; median [p5, p95] over the runs.')
    write_report(out_dir, [(f'{v:g}', s) for v, s in zip(values, stats, strict=True)],
                 f'Sweep of {name}', source, stem=stem, first=name)
    return stats
