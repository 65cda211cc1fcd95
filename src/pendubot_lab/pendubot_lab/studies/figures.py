"""Figures and tables of the experiment (matplotlib figures saved as PNG, no display).

`plot_cases` draws one joint angle of several runs like the thesis's figures 4.3-4.5: the
whole run on top, the balance phase enlarged below, angles in degrees, time in seconds,
the target as a line and the swing-up/balance switch of each run marked. `plot_sweep`
draws the metrics of a sweep against the swept value. `write_report` writes the metrics
as markdown tables (``metrics.md``) and JSON.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import json
import math
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
import numpy as np

from pendubot_lab.studies import metrics

STYLES = ('-', '--', ':', '-.', (0, (5, 1, 1, 1)))
COLOURS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple', 'tab:orange')
JOINTS = ('q1', 'q2')


@dataclass(frozen=True)
class Band:
    """One case of a figure: the median run and the spread of its ensemble.

    t (N,) [s]; q (N,) the median run's joint angle [rad]; catch: its catch time [s] or
    None; low, high (N,) the p5 and p95 of the angle over the runs at each sample [rad];
    runs: ensemble size.
    """

    label: str
    t: np.ndarray
    q: np.ndarray
    catch: float | None
    low: np.ndarray
    high: np.ndarray
    runs: int = 1


def plot_cases(path: Path | str, bands: Sequence[Band], joint: int, target: float,
               title: str, transient: float = 5.0) -> None:
    """Save a three-panel figure of joint ``joint`` (0: q1, 1: q2) of several cases.

    Top: the whole run; bottom left: the first ``transient`` seconds after the earliest
    catch; bottom right: the balance phase enlarged. Each case is its median run, with
    the p5-p95 band of its ensemble shaded; target [rad] drawn as a line; a dotted
    vertical marks each median run's switch from swing-up to balance.
    """
    fig = Figure(figsize=(10, 8))
    grid = fig.add_gridspec(2, 2, height_ratios=(1, 1.15))
    full = fig.add_subplot(grid[0, :])
    early = fig.add_subplot(grid[1, 0])
    zoom = fig.add_subplot(grid[1, 1], sharey=early)
    target_deg = math.degrees(target)
    catches = [b.catch for b in bands if b.catch is not None]
    first = min(catches) if catches else 0.0
    lows, highs = [target_deg], [target_deg]
    for i, band in enumerate(bands):
        q, low, high = (np.degrees(v) for v in (band.q, band.low, band.high))
        colour = COLOURS[i % len(COLOURS)]
        style: dict[str, Any] = dict(color=colour, linestyle=STYLES[i % len(STYLES)],
                                     linewidth=1.2)
        label = band.label + (f' (median of {band.runs}, p5-p95 shaded)' if band.runs > 1
                              else '')
        for ax in (full, early, zoom):
            if band.runs > 1:
                ax.fill_between(band.t, low, high, color=colour, alpha=0.2, linewidth=0)
            ax.plot(band.t, q, label=label, **style)
            if band.catch is not None:
                ax.axvline(band.catch, color=colour, linewidth=0.8, linestyle=':')
        if band.catch is not None:
            after = band.t >= band.catch
            lows.append(float(min(q[after].min(), low[after].min())))
            highs.append(float(max(q[after].max(), high[after].max())))
    for ax in (full, early, zoom):
        ax.axhline(target_deg, color='black', linewidth=0.9, linestyle='--',
                   label=f'target {JOINTS[joint]} = {target_deg:.0f} deg')
        ax.grid(True, alpha=0.3)
        ax.set_xlabel('t [s]')
    full.set_ylabel(f'{JOINTS[joint]} [deg]')
    early.set_ylabel(f'{JOINTS[joint]} [deg]')
    if catches:
        full.annotate('swing-up | balance', xy=(first, 1.0), xycoords=('data', 'axes fraction'),
                      xytext=(4, -12), textcoords='offset points', fontsize=8)
    margin = max(0.06 * (max(highs) - min(lows)), 0.5)
    early.set_ylim(min(lows) - margin, max(highs) + margin)
    early.set_xlim(first - 0.2, first + transient)
    zoom.set_xlim(first - 0.2, max(b.t[-1] for b in bands))
    early.set_title(f'first {transient:g} s of balance', fontsize=9)
    zoom.set_title('balance phase', fontsize=9)
    full.set_title(title)
    full.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


#: (metrics key, axis label) of the sweep panels
SWEEP_PANELS = (
    ('q1_ss_error_deg', 'q1 steady-state error [deg]'),
    ('q1_peak_deg', 'q1 peak error [deg]'),
    ('q1_overshoot_deg', 'q1 overshoot [deg]'),
    ('q1_oscillations', 'q1 oscillations'),
    ('q1_settling_s', 'q1 2 % settling [s]'),
    ('q1_reach_s', 'q1 within 2 deg of target [s]'),
    ('q1_iae_rad_s', 'IAE q1 [rad s]'),
    ('voltage_rms_v', 'voltage RMS [V]'),
)


def plot_sweep(path: Path | str, name: str, values: Sequence[float],
               results: Sequence[dict], base_label: str) -> None:
    """Save the sweep figure: one panel per `SWEEP_PANELS` entry against ``values``.

    results: per value, the ensemble statistics (metric -> `ensemble.distribution`); the
    median is drawn with a p5-p95 bar. A metric whose median is None (never settled,
    never within the band) is a red x on the panel's bottom edge.
    """
    fig = Figure(figsize=(14, 6.5))
    axes = fig.subplots(2, 4)
    x = np.asarray(values, dtype=float)
    log_x = bool(np.all(x > 0) and x.max() / x.min() > 10)

    def column(key: str, stat: str) -> np.ndarray:
        return np.array([np.nan if r[key][stat] is None else r[key][stat] for r in results],
                        dtype=float)

    for ax, (key, label) in zip(axes.flat, SWEEP_PANELS, strict=True):
        y = column(key, 'median')
        ax.errorbar(x, y, yerr=(y - column(key, 'p5'), column(key, 'p95') - y), fmt='o-',
                    color='tab:blue', ecolor='tab:blue', elinewidth=0.8, capsize=3)
        missing = np.isnan(y)
        if missing.any():
            ax.plot(x[missing], np.full(missing.sum(), 0.03), 'x', color='tab:red',
                    markersize=9, transform=ax.get_xaxis_transform(), label='never',
                    clip_on=False)
            ax.legend(fontsize=7)
        if log_x:
            ax.set_xscale('log')
            ax.minorticks_off()
        ax.set_xticks(x, [f'{v:g}' for v in x], fontsize=8)
        ax.set_xlabel(name)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f'Sweep of {name} ({base_label} otherwise)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


# ------------------------------------------------------------------------------ tables
def _fmt(value: float | None, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '—'
    return f'{value:.{digits}g}' if abs(value) < 1e4 else f'{value:.3e}'


def _fmt_distribution(d: dict, digits: int) -> str:
    """``median [p5, p95]`` of an `ensemble.distribution` (the median alone if the runs
    agree), with ``(k/N runs)`` when the metric is defined for only k of the N runs."""
    if d['median'] is None or d['p5'] == d['p95']:
        text = _fmt(d['median'], digits)
    else:
        text = f"{_fmt(d['median'], digits)} [{_fmt(d['p5'], digits)}, {_fmt(d['p95'], digits)}]"
    defined = sum(v is not None for v in d['values'])
    return text if d['median'] is None or defined == len(d['values']) else \
        f"{text} ({defined}/{len(d['values'])} runs)"


#: (column title, metrics key, significant digits) of the tables in metrics.md
TABLE_Q1 = (('catch [s]', 'catch_s', 3), ('q1 e_ss [rad]', 'q1_ss_error_rad', 3),
            ('q1 e_ss [deg]', 'q1_ss_error_deg', 3), ('q1 peak [deg]', 'q1_peak_deg', 3),
            ('q1 overshoot [deg]', 'q1_overshoot_deg', 3), ('[%]', 'q1_overshoot_pct', 3),
            ('q1 osc.', 'q1_oscillations', 3), ('q1 2% band [deg]', 'q1_band_deg', 2),
            ('q1 settling [s]', 'q1_settling_s', 3), ('q1 wander [deg]', 'q1_wander_deg', 2),
            ('q1 within 2 deg [s]', 'q1_reach_s', 3), ('IAE q1 [rad s]', 'q1_iae_rad_s', 3))
TABLE_Q2 = (('q2 e_ss [deg]', 'q2_ss_error_deg', 3), ('q2 peak [deg]', 'q2_peak_deg', 3),
            ('q2 overshoot [deg]', 'q2_overshoot_deg', 3), ('[%]', 'q2_overshoot_pct', 3),
            ('q2 osc.', 'q2_oscillations', 3), ('q2 2% band [deg]', 'q2_band_deg', 2),
            ('q2 settling [s]', 'q2_settling_s', 3), ('q2 wander [deg]', 'q2_wander_deg', 2),
            ('q2 within 2 deg [s]', 'q2_reach_s', 3), ('IAE q2 [rad s]', 'q2_iae_rad_s', 3),
            ('V rms [V]', 'voltage_rms_v', 3), ('V peak [V]', 'voltage_peak_v', 3))


def markdown_table(rows: Sequence[tuple[str, dict]], columns: Sequence[tuple[str, str, int]],
                   first: str = 'case') -> str:
    """A markdown table: one row per (name, statistics), the given columns, each cell
    ``median [p5, p95]``."""
    head = f'| {first} | runs | ' + ' | '.join(c[0] for c in columns) + ' |'
    rule = '|---|---:|' + '---:|' * len(columns)
    body = [f"| {name} | {m['runs']} | "
            + ' | '.join(_fmt_distribution(m[key], d) for _, key, d in columns) + ' |'
            for name, m in rows]
    return '\n'.join([head, rule, *body])


def write_report(out_dir: Path, rows: Sequence[tuple[str, dict]], title: str,
                 source: str, stem: str = 'metrics', first: str = 'case') -> None:
    """``<stem>.md`` (both tables, how they were made) and ``<stem>.json``.

    rows: (case label, ensemble statistics: ``runs`` and metric -> distribution) each;
    the JSON holds them under ``cases``.
    """
    text = (f'# {title}\n\n{source}\n\n' + markdown_table(rows, TABLE_Q1, first) + '\n\n'
            + markdown_table(rows, TABLE_Q2, first) + '\n\n— : not settled / not defined.\n\n'
            + '## Definitions\n' + metrics.__doc__.split('\n', 1)[1])
    (out_dir / f'{stem}.md').write_text(text)
    (out_dir / f'{stem}.json').write_text(json.dumps(
        {'source': source, 'cases': dict(rows)}, indent=2,
        allow_nan=False) + '\n')

