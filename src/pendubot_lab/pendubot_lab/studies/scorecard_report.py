"""The scorecard's files: scorecard.json, scorecard.md and the figures (PNG, no display).

`write_scorecard` writes, into one folder: ``scorecard.json`` (`Scorecard.as_json`),
``scorecard.md`` (ranking, thesis-experiment metrics, the score's terms, robustness),
``scorecard_q1.png`` / ``scorecard_q2.png`` (the law beside the laws of figure 4.4, in
its style: `figures.plot_cases`), ``scorecard_score.png`` (score and robustness score per
law) and the robustness benchmark's own files with a line for the law
(`robustness.write_outputs`: ``robustness_<criterion>.png``, ``robustness.md``/``.json``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
import numpy as np

from pendubot_lab.studies.figures import markdown_table, plot_cases
from pendubot_lab.studies.robustness import table, write_outputs
from pendubot_lab.studies.scorecard import METRICS, SCORE_TERMS, Scorecard
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE

#: The laws of figure 4.4 (the thesis's integrators), drawn beside the scored law.
FIGURE_LAWS = ('integral', 'conditional_mu0.25', 'conditional_mu0.15')
#: (column title, metric key, significant digits) of the thesis-experiment table.
COLUMNS = (('catch [s]', 'catch_s', 3), ('\\|e_ss\\| q1 [deg]', 'e_ss_deg', 3),
           ('IAE q1 [rad s]', 'iae_rad_s', 3), ('peak q1 [deg]', 'peak_deg', 3),
           ('within 2 deg [s]', 'within_2deg_s', 3), ('V rms [V]', 'voltage_rms_v', 3),
           ('max \\|V\\| [V]', 'voltage_peak_v', 3),
           ('int \\|V\\| dt [V s]', 'voltage_abs_integral_v_s', 3),
           ('smoothness [V]', 'voltage_smoothness_v', 3),
           ('int qdot^T qdot dt [rad^2/s]', 'velocity_cost_rad2_s', 3),
           ('score', 'score', 3))


def _cell(d: dict[str, Any], digits: int = 3) -> str:
    if d['median'] is None:
        return '—'
    if d['p5'] == d['p95']:
        return f"{d['median']:.{digits}g}"
    return f"{d['median']:.{digits}g} [{d['p5']:.{digits}g}, {d['p95']:.{digits}g}]"


def markdown(card: Scorecard) -> str:
    """The text of scorecard.md."""
    data = card.as_json()
    laws, s = data['laws'], card.settings
    names = data['ranking']
    lines = [f'# Scorecard: `{card.spec}` beside the thesis laws', '',
             f"Thesis experiment ({THESIS_DISTURBANCE:g} V disturbance, thesis swing-up): "
             f"{s['runs']} run(s) "
             f"of {s['duration_s']:g} s per law. Robustness: "
             + (f"{s['robustness_runs']} run(s) of {s['robustness_duration_s']:g} s per "
                f"level of {', '.join(s['criteria'])} (energy swing-up, "
                f'{THESIS_DISTURBANCE:g} V).'
                if s['criteria'] else 'not run.')
             + ' All in-process, on the ensemble seeds of the experiment (run 0 '
             'unperturbed). Values: median [p5, p95] over the runs.', '',
             '## Ranking', '', '| rank | law | score | robustness score | in balance |',
             '|---:|---|---:|---:|---:|']
    for rank, name in enumerate(names, 1):
        held = sum(v or 0 for v in laws[name]['success']['values'])
        robust = data['robustness_score'].get(name)
        lines.append(f"| {rank} | {name} | {_cell(laws[name]['score'])} | "
                     f"{'—' if robust is None else f'{robust:.2f}'} | "
                     f"{held:g}/{s['runs']} |")
    rows = [(n, {'runs': s['runs'], **laws[n]}) for n in names]
    lines += ['', '## Thesis experiment', '', markdown_table(rows, COLUMNS, first='law'), '',
              'After the catch; q1 about its target, V the command. '
              + '; '.join(f'{k}: {v}' for k, v in METRICS.items() if k != 'score') + '.', '',
              'The cases: ' + '; '.join(f'{n}: {card.cases[n].label}' for n in names) + '.', '',
              '## The score', '',
              f"score = {data['score']['formula']}, per run; success = 1 for a run caught "
              'and in balance to the end (else the score is 0); a cost marked per second is '
              "divided by the run's balance time (end - catch) first; an unbounded cost "
              '(never within 2 deg) counts 1. The median term of each law (0: no cost, 1: '
              'at or beyond the normaliser):', '',
              '| cost c_i | n_i | w_i | ' + ' | '.join(names) + ' |',
              '|---|---:|---:|' + '---:|' * len(names)]
    for term in SCORE_TERMS:
        per = ' per s of balance' if term.per_second else ''
        lines.append(f'| {term.metric}{per} | {term.normaliser:g} {term.unit} | '
                     f'{term.weight:g} | ' + ' | '.join(
                         f"{data['score_terms'][n][term.metric]:.2f}" for n in names) + ' |')
    if card.robustness:
        keys = list(card.robustness)
        lines += ['', '## Robustness', '', 'Success fraction per criterion (caught within '
                  '5 s, in balance to the end, link 2 within 0.3 rad of upright over the last '
                  'second) and the robustness score (their mean):', '',
                  '| law | ' + ' | '.join(keys) + ' | robustness score |',
                  '|---|' + '---:|' * (len(keys) + 1)]
        for name in names:
            fractions = data['robustness'][name]
            lines.append(f'| {name} | ' + ' | '.join(f'{fractions[k]:.2f}' for k in keys)
                         + f" | {data['robustness_score'][name]:.2f} |")
        lines += ['', 'Per level: |e_ss| and IAE of q1 over the successful runs.', '',
                  table(card.robustness)]
    return '\n'.join(lines) + '\n'


def plot_scores(path: Path, card: Scorecard) -> None:
    """Bars of the score (median, p5-p95) and the robustness score per law, best first."""
    data = card.as_json()
    names = data['ranking'][::-1]
    fig = Figure(figsize=(10, 0.5 * len(names) + 1.6))
    axes = fig.subplots(1, 2 if card.robustness else 1, sharey=True, squeeze=False)[0]
    y = np.arange(len(names))
    score = [data['laws'][n]['score'] for n in names]
    med = np.array([d['median'] for d in score], dtype=float)
    colours = ['tab:orange' if n == card.name else 'tab:blue' for n in names]
    axes[0].barh(y, med, color=colours, xerr=[med - np.array([d['p5'] for d in score]),
                                              np.array([d['p95'] for d in score]) - med],
                 capsize=3)
    axes[0].set_yticks(y, names)
    axes[0].set_xlim(0, 1)
    axes[0].set_xlabel('score (median, p5-p95), thesis experiment')
    if card.robustness:
        axes[1].barh(y, [data['robustness_score'][n] for n in names], color=colours)
        axes[1].set_xlim(0, 1)
        axes[1].set_xlabel('robustness score (mean success fraction)')
    for ax in axes:
        ax.grid(axis='x', alpha=0.3)
    fig.suptitle(f'Scorecard of {card.spec!r} (orange) beside the thesis laws')
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def write_scorecard(card: Scorecard, out_dir: Path | str) -> list[Path]:
    """Write every file of the scorecard (module docstring) into ``out_dir``; their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / 'scorecard.json', out / 'scorecard.md']
    written[0].write_text(json.dumps(card.as_json(), indent=1, allow_nan=False) + '\n')
    written[1].write_text(markdown(card))
    drawn = [*FIGURE_LAWS, card.name]
    s = card.settings
    for joint, stem in ((0, 'scorecard_q1'), (1, 'scorecard_q2')):
        path = out / f'{stem}.png'
        case = card.cases[drawn[0]]
        plot_cases(path, [card.ensembles[n].band(joint, card.cases[n].label) for n in drawn],
                   joint, case.target()[joint],
                   f"{('q1', 'q2')[joint]}: {card.spec!r} beside the integrators of figure "
                   f"4.4\n{s['runs']} run(s) of {s['duration_s']:g} s per law, in-process")
        written.append(path)
    plot_scores(out / 'scorecard_score.png', card)
    written.append(out / 'scorecard_score.png')
    if card.robustness:
        written += write_outputs(card.robustness, out)
    return written
