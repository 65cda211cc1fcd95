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
from typing import Any

import numpy as np

from pendubot_controller.gains import gains_for
from pendubot_lab.loop.closed_loop import Trajectory
from pendubot_lab.loop.ensemble import distribution, map_runs, median_run
from pendubot_lab.loop.progress_bar import ProgressBar
from pendubot_lab.recording.bag import csv_path_for
from pendubot_lab.recording.reading import write_csv
from pendubot_lab.rig.isolation import claim_free_domain_id
from pendubot_lab.studies.case_recording import run_on_graph
from pendubot_lab.studies.experiment import (
    DEFAULT_GAMMA,
    FIGURES,
    SWEEP_BASE,
    THESIS_CASES,
    Case,
    run_in_process,
    run_metrics,
    table_from_trajectory,
)
from pendubot_lab.studies.figures import Band, plot_cases, plot_sweep, write_report
from pendubot_lab.studies.offset_decay import (
    plot_offset_time_constants,
    predicted_offset_time_constants,
)
from pendubot_model.param_spec import number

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
    recorded_digest: str = ''  # `comparable_digest`, to check a graph run against


def whole_run(outcome: RunOutcome) -> Trajectory:
    """The whole trajectory ``outcome`` keeps (run 0's); ValueError for another run's."""
    if outcome.trajectory is None:
        raise ValueError('only run 0 keeps its whole trajectory')
    return outcome.trajectory


def outcome_of(case: Case, traj: Trajectory) -> RunOutcome:
    """The `RunOutcome` of a run (the whole trajectory kept for run 0)."""
    return RunOutcome(traj.x[:, (0, 2)].copy(), traj.voltage.copy(), traj.catch_time(),
                      traj.digest(), traj if case.run == 0 else None, comparable_digest(traj))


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
        """`experiment.run_metrics` of each run."""
        target = self.case.target()
        return [run_metrics(self.t, o.q, o.voltage, o.catch, target) for o in self.outcomes]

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


def graph_members(runs: int, graph_runs: int | str) -> int:
    """How many members (0..n-1) of an ensemble of ``runs`` run on the graph: ``graph_runs``
    as a number, or ``'all'``."""
    if graph_runs == 'all':
        return runs
    if not isinstance(graph_runs, int) or graph_runs < 0:
        raise ValueError(f"graph_runs must be a count >= 0 or 'all', got {graph_runs!r}")
    return min(graph_runs, runs)


def comparable_digest(traj: Trajectory) -> str:
    """`Trajectory.digest` of what a recording of the run holds: the voltage applied over
    the interval after the last sample is not recorded yet, so it counts as ``nan``."""
    return replace(traj, applied=np.append(traj.applied[:-1], np.nan)).digest()


def run_ensembles(cases: Sequence[Case], duration: float, runs: int, out_dir: Path | None,
                  graph_runs: int | str = 0, executor: Executor | None = None,
                  domain_id: int | None = None, csv: bool = True
                  ) -> dict[str, CaseEnsemble]:
    """Every case's ensemble; run 0's CSV (and from the graph its bag) in ``out_dir``.

    Every member runs in-process, all of them at once through ``executor`` (in this process
    if None). The first ``graph_runs`` members of each case (`graph_members`) also run on
    the lockstep graph, one after another, recorded; each recording must equal its
    in-process twin digest for digest (`comparable_digest`), else RuntimeError: the graph
    is the lab, the in-process loop its fast twin.
    """
    jobs = [m for case in cases for m in members(case, runs)]
    on_graph = [m for m in jobs if m.run < graph_members(runs, graph_runs)]
    bar = ProgressBar(len(jobs), duration, graph_runs=len(on_graph))
    bar.start(f'{len(jobs)} runs in-process')
    outcomes = map_runs(run_member, [(m, duration) for m in jobs], executor,
                        lambda done, _total: bar.finish_one())
    if on_graph:
        assert out_dir is not None, 'graph runs are recorded to out_dir'
        domain_id = claim_free_domain_id() if domain_id is None else domain_id
        twins = {(m.key, m.run): o for m, o in zip(jobs, outcomes, strict=True)}
        for member in on_graph:
            bar.start(f'{member.key} #{member.run} graph')
            stem = member.key if member.run == 0 else f'{member.key}_run{member.run}'
            path = out_dir / stem  # a bag directory
            traj = run_on_graph(member, duration, path, domain_id, bar.show,
                                log=out_dir / f'{member.key}.log')
            twin = twins[member.key, member.run]
            if comparable_digest(traj) != twin.recorded_digest:
                raise RuntimeError(
                    f'{member.key} run {member.run}: the graph run differs from its '
                    f'in-process twin (digest {comparable_digest(traj)[:12]} against '
                    f'{twin.recorded_digest[:12]}); the recording is in {path}')
            if member.run:  # keep run 0's recording; the ensemble file keeps the rest
                shutil.rmtree(path)
                csv_path_for(path).unlink(missing_ok=True)
            bar.finish_graph_run()
    graph_keys = {m.key for m in on_graph}
    results: dict[str, CaseEnsemble] = {}
    for i, case in enumerate(cases):
        mine = outcomes[i * runs:(i + 1) * runs]
        results[case.key] = CaseEnsemble(case, whole_run(mine[0]).t, mine)
        if out_dir is not None:
            results[case.key].save(out_dir / f'{case.key}_ensemble.npz')
            if csv and case.key not in graph_keys:
                write_csv(table_from_trajectory(whole_run(mine[0])), out_dir / f'{case.key}.csv')
    return results


def graph_note(runs: int, graph_runs: int | str) -> str:
    """Which runs of each ensemble came from the graph, for reports and figure captions."""
    n = graph_members(runs, graph_runs)
    if n == 0:
        return 'all runs in-process'
    if n == runs:
        return 'every run from the lockstep graph (each equal to its in-process twin)'
    graph = 'run 0' if n == 1 else f'runs 0-{n - 1}'
    rest = f'run {n}' if n == runs - 1 else f'runs {n}-{runs - 1}'
    return (f'{graph} from the lockstep graph (recorded, digest equal to the in-process '
            f'twin), {rest} in-process')


def run_experiment(out_dir: Path | str, duration: float = 60.0, graph_runs: int | str = 1,
                   cases: Sequence[Case] = THESIS_CASES, runs: int = 16, reuse: bool = False,
                   domain_id: int | None = None, executor: Executor | None = None
                   ) -> dict[str, dict]:
    """Run the thesis cases as ensembles; write figures and metrics; return the
    statistics per case key.

    graph_runs: members of each case that also run on the graph (`run_ensembles`; default
    run 0, the thesis run; 0: none, ``'all'``: every one). reuse: run nothing, redraw from
    the ``_ensemble.npz`` files of an earlier run in ``out_dir``. domain_id: of the graph
    runs (default: a free one).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if reuse:
        ensembles = {c.key: CaseEnsemble.load(c, out_dir / f'{c.key}_ensemble.npz')
                     for c in cases}
        runs = len(next(iter(ensembles.values())).outcomes)
        origin = 'redrawn from the saved runs'
    else:
        ensembles = run_ensembles(cases, duration, runs, out_dir, graph_runs, executor,
                                  domain_id)
        origin = graph_note(runs, graph_runs)
    by_key = {c.key: c for c in cases}
    extra = tuple(k for k in by_key if k not in {c.key for c in THESIS_CASES})
    for stem, (thesis_keys, joint, title) in FIGURES.items():
        keys = thesis_keys + extra
        if all(k in ensembles for k in thesis_keys):
            plot_cases(out_dir / f'{stem}.png',
                       [ensembles[k].band(joint, by_key[k].label) for k in keys], joint,
                       by_key[keys[0]].target()[joint], f'{title}\n{origin}')
    stats = {c.key: ensembles[c.key].statistics() for c in cases}
    source = (f'{duration:g} s of simulated time per run, {runs} run(s) per case (run 0 '
              'unperturbed, the others with the start and the encoder zero moved within one '
              f'count): {origin}; metrics of the true angles, median [p5, p95] over the runs.')
    write_report(out_dir, [(by_key[k].label, s) for k, s in stats.items()],
                 'Metrics of the thesis experiment', source)
    return stats


def sweep_cases(base: Case, name: str, values: Sequence[float]) -> list[Case]:
    """The cases of a sweep of ``name``: ``base`` with each value, keys (file stems)
    ``<base key>_<name>_<value>``."""
    cases = []
    for v in values:
        swept: dict[str, Any] = {name: v}  # name is a field of Case (experiment.SWEEPABLE)
        cases.append(replace(base, key=f'{base.key}_{name}_{v:g}', label=f'{name} = {v:g}',
                             **swept))
    return cases


def run_sweep(name: str, values: Sequence[float], out_dir: Path | str,
              duration: float = 60.0, graph_runs: int | str = 1, base: Case = SWEEP_BASE,
              runs: int = 16, executor: Executor | None = None) -> list[dict]:
    """An ensemble of the base case for each value of ``name``; plot and table.

    graph_runs: as for `run_experiment`, per value. Files: ``sweep_<name>.png/.md/.json``
    (``sweep_<name>_<base key>`` for another base), and each value's graph recording of
    run 0. Returns the statistics per value.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = sweep_cases(base, name, values)
    ensembles = run_ensembles(cases, duration, runs, out_dir, graph_runs, executor=executor,
                              csv=False)
    stats = [ensembles[c.key].statistics() for c in cases]
    stem = f'sweep_{name}' + ('' if base == SWEEP_BASE else f'_{base.key}')
    origin = graph_note(runs, graph_runs)
    plot_sweep(out_dir / f'{stem}.png', name, list(values), stats, f'{base.label}; {origin}')
    source = (f"Sweep of {name} around '{base.label}', {duration:g} s each, {runs} run(s) "
              f'per value: {origin}; median [p5, p95] over the runs.')
    write_report(out_dir, [(f'{v:g}', s) for v, s in zip(values, stats, strict=True)],
                 f'Sweep of {name}', source, stem=stem, first=name)
    settings = base.settings()
    if base.mode == 'conditional':
        gains = gains_for(settings.gain_source, settings.target_q1)
        law = settings.law_values()
        gamma = number(law, 'gamma') if 'gamma' in law else DEFAULT_GAMMA
        predicted = predicted_offset_time_constants(gains, name, list(values), base.mu, gamma)
        if predicted is not None:
            plot_offset_time_constants(out_dir / f'{stem}_offset_tau.png', name, list(values),
                                       stats, predicted, f'{base.label}; {origin}')
    return stats
