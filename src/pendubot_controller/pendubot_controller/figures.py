"""Figures of the experiment (matplotlib, Agg backend: no display needed).

`plot_cases` draws one joint angle of several runs like the thesis's figures 4.3-4.5: the
whole run on top, the balance phase enlarged below, angles in degrees, time in seconds,
the target as a line and the swing-up/balance switch of each run marked. `plot_sweep`
draws the metrics of a sweep against the swept value.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (the backend must be chosen first)
import numpy as np  # noqa: E402

from pendubot_controller.closed_loop import Trajectory  # noqa: E402

STYLES = ('-', '--', ':', '-.', (0, (5, 1, 1, 1)))
COLOURS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple', 'tab:orange')
JOINTS = ('q1', 'q2')


def plot_cases(path: Path | str, runs: Sequence[tuple[str, Trajectory]], joint: int,
               target: float, title: str, transient: float = 5.0) -> None:
    """Save a three-panel figure of joint ``joint`` (0: q1, 1: q2) of ``runs`` to ``path``.

    Top: the whole run; bottom left: the first ``transient`` seconds after the earliest
    catch; bottom right: the balance phase enlarged. runs: (legend label, trajectory)
    each; target [rad] drawn as a line; a dotted vertical marks each run's switch from
    swing-up to balance.
    """
    fig = plt.figure(figsize=(10, 8))
    grid = fig.add_gridspec(2, 2, height_ratios=(1, 1.15))
    full = fig.add_subplot(grid[0, :])
    early = fig.add_subplot(grid[1, 0])
    zoom = fig.add_subplot(grid[1, 1], sharey=early)
    target_deg = math.degrees(target)
    catches = [c for c in (t.catch_time() for _, t in runs) if c is not None]
    first = min(catches) if catches else 0.0
    lows, highs = [target_deg], [target_deg]
    for i, (label, traj) in enumerate(runs):
        q = np.degrees(traj.x[:, 2 * joint])
        style = dict(color=COLOURS[i % len(COLOURS)], linestyle=STYLES[i % len(STYLES)],
                     linewidth=1.2)
        catch = traj.catch_time()
        for ax in (full, early, zoom):
            ax.plot(traj.t, q, label=label, **style)
            if catch is not None:
                ax.axvline(catch, color=style['color'], linewidth=0.8, linestyle=':')
        if catch is not None:
            after = q[traj.t >= catch]
            lows.append(float(after.min()))
            highs.append(float(after.max()))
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
    zoom.set_xlim(first - 0.2, max(t.t[-1] for _, t in runs))
    early.set_title(f'first {transient:g} s of balance', fontsize=9)
    zoom.set_title('balance phase', fontsize=9)
    full.set_title(title)
    full.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: (metrics key, axis label, absolute value?) of the sweep panels
SWEEP_PANELS = (
    ('q1_ss_error_deg', '|q1 steady-state error| [deg]', True),
    ('q1_peak_deg', 'q1 peak error [deg]', False),
    ('q1_overshoot_deg', 'q1 overshoot [deg]', False),
    ('q1_oscillations', 'q1 oscillations', False),
    ('q1_settling_s', 'q1 2 % settling [s]', False),
    ('q1_reach_s', 'q1 within 2 deg of target [s]', False),
    ('q1_iae_rad_s', 'IAE q1 [rad s]', False),
    ('voltage_rms_v', 'voltage RMS [V]', False),
)


def plot_sweep(path: Path | str, name: str, values: Sequence[float],
               results: Sequence[dict], base_label: str) -> None:
    """Save the sweep figure: one panel per `SWEEP_PANELS` entry against ``values``.

    A metric that is None (never settled, never within the band) is a red x on the
    panel's bottom edge.
    """
    fig, axes = plt.subplots(2, 4, figsize=(14, 6.5))
    x = np.asarray(values, dtype=float)
    log_x = bool(np.all(x > 0) and x.max() / x.min() > 10)
    for ax, (key, label, absolute) in zip(axes.flat, SWEEP_PANELS, strict=True):
        y = np.array([np.nan if r.get(key) is None else r[key] for r in results], dtype=float)
        if absolute:
            y = np.abs(y)
        ax.plot(x, y, 'o-', color='tab:blue')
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
    plt.close(fig)
