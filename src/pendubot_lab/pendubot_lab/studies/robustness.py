"""Robustness benchmark of the balance laws on rigs that are not ideal.

The criteria follow the robustness part of the double_pendulum project's benchmark: model
inaccuracies, measurement resolution, torque noise, amplifier (torque) response, delay and
perturbations. Each criterion varies one rig setting over a few levels (`CRITERIA`); every
level runs each balance law (`LAWS`: none, integral, conditional with mu 0.25 and 0.15)
from hanging with the energy swing-up, the thesis disturbance -1.6 V in the balance phase
and the thesis gains at 75 deg, over an ensemble (`ensemble.perturbed`: start and encoder
zero within a count; noise and pulses also drawn with the run's seed).

Per condition: the success rate (caught within 5 s and in balance to the end, link 2
within 0.3 rad of upright over the last second) and, over the successful runs, median and
p5-p95 of the q1 steady-state error |e_ss| [deg], the q1 IAE [rad s] and the voltage RMS
[V] after the catch (pendubot_lab.studies.metrics). Runs go through an executor
(`ensemble.lab_executor`: a local process pool or a Dask cluster).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
import json
import math
from pathlib import Path
from typing import Any, cast

from matplotlib.figure import Figure
import numpy as np

from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import BALANCE, PHASES, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import distribution, map_runs, perturbed
from pendubot_lab.studies.metrics import balance_metrics
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE, THESIS_LAWS
from pendubot_model.model import wrap_angle

#: (integrator mode, mu) of a law; mu None: the law's own default, and mu goes only to a
#: law that declares it.
LawSetting = tuple[str, float | None]
#: Law key -> (integrator mode, mu): the thesis's laws.
LAWS: dict[str, LawSetting] = {key: (spec, mu) for key, (_, spec, mu) in THESIS_LAWS.items()}


@dataclass(frozen=True)
class Criterion:
    """One robustness criterion: the LoopConfig field it varies, its levels and labels."""

    key: str
    title: str
    field: str
    levels: tuple[Any, ...]
    labels: tuple[str, ...]


CRITERIA = (
    Criterion('model', 'model inaccuracy: all th_i scaled', 'th_scale',
              tuple((s,) * 5 for s in (0.9, 0.95, 1.0, 1.05, 1.1)),
              ('x0.90', 'x0.95', 'x1.00', 'x1.05', 'x1.10')),
    Criterion('resolution', 'measurement resolution: encoder counts/rev', 'counts_per_rev',
              (250, 500, 1250, 5000), ('250', '500', '1250', '5000')),
    Criterion('torque_noise', 'torque noise: std at the motor [V]', 'torque_noise',
              (0.0, 0.05, 0.1, 0.2), ('0', '0.05', '0.1', '0.2')),
    Criterion('amplifier', 'amplifier response: first-order lag [ms]',
              'amplifier_time_constant', (0.0, 0.002, 0.005, 0.01), ('0', '2', '5', '10')),
    Criterion('delay', 'delay: whole samples of 2 ms', 'delay_samples', (0, 1, 2, 3),
              ('0', '1', '2', '3')),
    Criterion('perturbation', 'perturbations: 50 ms torque pulses every 1-3 s [V]',
              'pulse_amplitude', (0.0, 0.5, 1.0, 2.0), ('0', '0.5', '1', '2')),
)
CRITERIA_BY_KEY = {c.key: c for c in CRITERIA}
METRICS = ('e_ss_deg', 'iae_rad_s', 'voltage_rms_v')


def with_law(spec: str, laws: Mapping[str, LawSetting] = LAWS
             ) -> tuple[str, dict[str, LawSetting]]:
    """The key of the law named by ``spec`` (an integrator mode, passed on unchanged as
    `SupervisorSettings.integrator_mode`, with its own defaults) and ``laws`` with it:
    the key is ``spec``, or ``'<spec> (--law)'`` where ``laws`` has a law of that name."""
    key = spec if spec not in laws else f'{spec} (--law)'
    return key, {**laws, key: (spec, None)}


def base_config(law: str, duration: float, laws: Mapping[str, LawSetting] = LAWS
                ) -> LoopConfig:
    """The benchmark's nominal run of a law (a key of ``laws``): energy swing-up, thesis
    gains and target, -1.6 V in balance."""
    mode, mu = laws[law]
    return LoopConfig(duration=duration, supervisor=SupervisorSettings(
        integrator_mode=mode, law_params=law_params_of(mode, {} if mu is None else {'mu': mu}),
        disturbance_voltage=THESIS_DISTURBANCE, swing_up_method='energy'))


def condition_config(criterion: Criterion, level: int, law: str, run: int,
                     duration: float, laws: Mapping[str, LawSetting] = LAWS) -> LoopConfig:
    """Run ``run`` of ``law`` (a key of ``laws``) at level index ``level`` of ``criterion``."""
    config = base_config(law, duration, laws).with_changes(
        **{criterion.field: criterion.levels[level]}, effects_seed=run)
    return perturbed(config, run)


def run_one(config: LoopConfig) -> dict[str, Any]:
    """Simulate one run; its success and metrics (see the module docstring)."""
    traj = simulate(config)
    caught = traj.catch_time()
    balanced = caught is not None and caught < 5.0
    if balanced:
        after = traj.t >= caught
        upright = np.abs([wrap_angle(a) for a in
                          traj.x[traj.t > traj.t[-1] - 1.0, 0]
                          + traj.x[traj.t > traj.t[-1] - 1.0, 2] - math.pi / 2])
        balanced = bool(np.all(traj.phase[after] == PHASES.index(BALANCE))
                        and upright.max() < 0.3)
    out: dict[str, Any] = {'success': balanced, 'catch_s': caught}
    if not balanced:
        return {**out, **dict.fromkeys(METRICS)}
    q_ref = (config.supervisor.target_q1, math.pi / 2 - config.supervisor.target_q1)
    m = balance_metrics(traj.t, traj.x[:, 0], traj.x[:, 2], traj.voltage, caught, q_ref)
    e_ss = cast(float, m['q1_ss_error_deg'])  # a number: the arm was caught
    return {**out, 'e_ss_deg': abs(e_ss), 'iae_rad_s': m['q1_iae_rad_s'],
            'voltage_rms_v': m['voltage_rms_v']}


def run_benchmark(criteria: tuple[Criterion, ...] = CRITERIA,
                  laws: tuple[str, ...] = tuple(LAWS), runs: int = 4,
                  duration: float = 20.0, executor: Executor | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  settings: Mapping[str, LawSetting] = LAWS
                  ) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """results[criterion key][law] = one summary per level: ``success_rate`` and a
    `distribution` of each metric over the successful runs (and ``catch_s``). laws: keys
    of ``settings`` (`LAWS` and what `with_law` adds)."""
    items = [(c, level, law, run) for c in criteria for level in range(len(c.levels))
             for law in laws for run in range(runs)]
    configs = [condition_config(c, level, law, run, duration, settings)
               for c, level, law, run in items]
    outcomes = map_runs(run_one, configs, executor, progress)
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for c in criteria:
        results[c.key] = {}
        for law in laws:
            rows = []
            for level in range(len(c.levels)):
                got = [o for (ci, li, lw, _), o in zip(items, outcomes, strict=True)
                       if ci is c and li == level and lw == law]
                ok = [o for o in got if o['success']]
                rows.append({'level': c.labels[level], 'runs': len(got),
                             'success_rate': len(ok) / len(got),
                             'catch_s': distribution([o['catch_s'] for o in ok]),
                             **{k: distribution([o[k] for o in ok]) for k in METRICS}})
            results[c.key][law] = rows
    return results


def _fmt(d: dict[str, Any], digits: int = 2) -> str:
    if d['median'] is None:
        return '-'
    return f"{d['median']:.{digits}f} [{d['p5']:.{digits}f}, {d['p95']:.{digits}f}]"


def table(results: dict[str, dict[str, list[dict[str, Any]]]]) -> str:
    """Markdown: per criterion, level and law the success rate and median [p5, p95]."""
    lines = []
    for key, by_law in results.items():
        c = CRITERIA_BY_KEY[key]
        lines += [f'### {c.title}', '',
                  '| level | law | success | e_ss [deg] | IAE q1 [rad s] | V rms [V] |',
                  '|---|---|---|---|---|---|']
        for level in range(len(next(iter(by_law.values())))):
            for law, rows in by_law.items():
                r = rows[level]
                lines.append(f"| {r['level']} | {law} | {r['success_rate']:.0%} | "
                             f"{_fmt(r['e_ss_deg'])} | {_fmt(r['iae_rad_s'])} | "
                             f"{_fmt(r['voltage_rms_v'], 3)} |")
        lines.append('')
    return '\n'.join(lines)


def write_outputs(results: dict[str, dict[str, list[dict[str, Any]]]], out_dir: Path | str
                  ) -> list[Path]:
    """robustness_<criterion>.png (success, e_ss, IAE, V rms against the level, median
    with p5-p95 bars, one line per law), robustness.md and robustness.json."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key, by_law in results.items():
        c = CRITERIA_BY_KEY[key]
        fig = Figure(figsize=(16, 3.8))
        axes = fig.subplots(1, 4)
        labels = [r['level'] for r in next(iter(by_law.values()))]
        x = np.arange(len(labels))
        for j, (law, rows) in enumerate(by_law.items()):
            dx = (j - (len(by_law) - 1) / 2) * 0.06
            axes[0].plot(x + dx, [100 * r['success_rate'] for r in rows], 'o-', label=law)
            for ax, metric in zip(axes[1:], METRICS, strict=True):
                med = np.array([np.nan if r[metric]['median'] is None else r[metric]['median']
                                for r in rows])
                lo = np.array([np.nan if r[metric]['p5'] is None else r[metric]['p5']
                               for r in rows])
                hi = np.array([np.nan if r[metric]['p95'] is None else r[metric]['p95']
                               for r in rows])
                ax.errorbar(x + dx, med, yerr=[med - lo, hi - med], fmt='o-', capsize=3)
        for ax, label in zip(axes, ('success [%]', '|e_ss| q1 [deg]', 'IAE q1 [rad s]',
                                    'voltage RMS [V]'), strict=True):
            ax.set_xticks(x, labels)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0].set_ylim(-5, 105)
        axes[0].legend(fontsize=8)
        fig.suptitle(f'{c.title} (median, p5-p95 over the successful runs)')
        fig.tight_layout()
        path = out / f'robustness_{key}.png'
        fig.savefig(path, dpi=90)
        written.append(path)
    (out / 'robustness.md').write_text(table(results))
    (out / 'robustness.json').write_text(json.dumps(results, indent=1))
    return written + [out / 'robustness.md', out / 'robustness.json']
