"""How fast a balance law removes the disturbance's offset: the linear prediction for the
conditional integrator, and the time constant fitted to a run.

Inside its boundary layer the conditional law is linear: u = -(k / mu) (h . e + sigma),
sigma' = gamma h . e (thesis eq. 2.9 with |y + sigma| <= mu). With the arm's linearisation
(A (4, 4), B (4, 1)) at the target the closed loop in [e, sigma] is

    d/dt [e; sigma] = [[A - (k/mu) B h^T, -(k/mu) B], [gamma h^T, 0]] [e; sigma],

and the offset that a constant disturbance leaves decays with its slowest eigenvalue:
tau = -1 / max Re(lambda). For the thesis's h, k = 3 and mu = 0.25 that is 14.6 s at
gamma = 1, and it approaches about 6.7 s as gamma grows: a fast integrator holds y = h . e
at zero, and the arm's motion along y = 0 is as slow as the slowest zero of
h (sI - A)^-1 B, at s = -0.150 /s. No gamma makes the offset go faster than that zero.
"""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.figure import Figure
import numpy as np

from pendubot_controller.gains import BalanceGains, linearised_at
from pendubot_model.model import NOMINAL, PendubotParams

#: The fit starts this long after the catch [s] (the catch transient is over) ...
FIT_START_S = 1.0
#: ... and ends this long after it [s], or where the offset is below FIT_FLOOR_RAD.
FIT_END_S = 30.0
#: [rad] below this the 1 s mean |q1 error| is left out: the floor that quantised sensing
#: leaves (about 0.015 rad for mu = 0.25) is no decay.
FIT_FLOOR_RAD = 0.05
#: The fit needs at least this much time above the floor [s].
FIT_MIN_SPAN_S = 3.0


def conditional_loop_matrix(gains: BalanceGains, mu: float, gamma: float,
                            params: PendubotParams = NOMINAL) -> np.ndarray:
    """The (5, 5) closed-loop matrix in [e, sigma] of the conditional law inside its
    boundary layer (module docstring), linearised at ``gains.q_ref``."""
    A, B = linearised_at(float(gains.q_ref[0]), params)
    h = np.asarray(gains.h, dtype=float).reshape(1, 4)
    g = gains.k / mu
    top = np.hstack([A - g * B @ h, -g * B])
    bottom = np.hstack([gamma * h, np.zeros((1, 1))])
    return np.vstack([top, bottom])


def linear_offset_time_constant(gains: BalanceGains, mu: float, gamma: float,
                                params: PendubotParams = NOMINAL) -> float:
    """tau [s] = -1 / max Re(lambda) of `conditional_loop_matrix`: how fast the linear
    conditional loop removes a constant disturbance's offset (inf if it does not)."""
    slowest = float(np.max(np.linalg.eigvals(conditional_loop_matrix(gains, mu, gamma,
                                                                      params)).real))
    return -1.0 / slowest if slowest < 0.0 else math.inf


def moving_mean(t: np.ndarray, values: np.ndarray, window: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Trailing moving mean of values: (N,) over ``window`` [s] -> (end times, means)."""
    n = max(int(round(window / (t[1] - t[0]))), 1)
    c = np.cumsum(np.insert(np.asarray(values, dtype=float), 0, 0.0))
    return t[n - 1:], (c[n:] - c[:-n]) / n


def fitted_offset_time_constant(t: np.ndarray, e1: np.ndarray, t_catch: float | None
                                ) -> float | None:
    """tau [s] of a log-linear fit |e1| ~ a exp(-t / tau) to a run's offset.

    t: (N,) [s]; e1: (N,) q1 - q1_ref [rad]; t_catch [s]. The 1 s moving mean of |e1| is
    fitted from FIT_START_S to FIT_END_S after the catch, where it is above FIT_FLOOR_RAD.
    None if the run was not caught, spent less than FIT_MIN_SPAN_S above the floor, or its
    offset does not decay.
    """
    if t_catch is None or len(t) < 2:
        return None
    tm, mean = moving_mean(np.asarray(t, dtype=float), np.abs(np.asarray(e1, dtype=float)))
    window = (tm >= t_catch + FIT_START_S) & (tm <= t_catch + FIT_END_S) & (mean > FIT_FLOOR_RAD)
    if not window.any() or np.ptp(tm[window]) < FIT_MIN_SPAN_S:
        return None
    slope = float(np.polyfit(tm[window], np.log(mean[window]), 1)[0])
    return -1.0 / slope if slope < 0.0 else None


def predicted_offset_time_constants(base_gains: BalanceGains, name: str,
                                    values: list[float], mu: float, gamma: float
                                    ) -> list[float] | None:
    """The linear tau [s] for each value of a sweep of ``name`` ('mu' or 'gamma', the
    other held at ``mu``/``gamma``); None for a sweep of anything else."""
    if name not in ('mu', 'gamma'):
        return None
    return [linear_offset_time_constant(base_gains, v if name == 'mu' else mu,
                                        v if name == 'gamma' else gamma) for v in values]


def plot_offset_time_constants(path: Path | str, name: str, values: list[float],
                               stats: list[dict], predicted: list[float], title: str) -> None:
    """Save a PNG of the fitted offset time constant (median, p5-p95 of the runs'
    ``offset_tau_s``) against ``values`` of ``name``, beside the linear prediction."""
    fig = Figure(figsize=(6.5, 4.2))
    ax = fig.subplots()
    x = np.asarray(values, dtype=float)
    fitted = [s['offset_tau_s'] for s in stats]

    def column(stat: str) -> np.ndarray:
        return np.array([np.nan if f[stat] is None else f[stat] for f in fitted])

    med = column('median')
    ax.errorbar(x, med, yerr=(med - column('p5'), column('p95') - med), fmt='o',
                color='tab:blue', capsize=3,
                label=f"emulator: median, p5-p95 of {stats[0]['runs']} runs")
    dense = np.geomspace(x.min(), x.max(), 200) if x.min() > 0 else x
    ax.plot(x, predicted, 's', color='tab:orange', markersize=4)
    ax.plot(dense, np.interp(dense, x, predicted), '-', color='tab:orange',
            label='linear analysis (boundary layer)')
    if x.min() > 0 and x.max() / x.min() > 10:
        ax.set_xscale('log')
        ax.minorticks_off()
    ax.set_xticks(x, [f'{v:g}' for v in x])
    ax.set_xlabel(name)
    ax.set_ylabel('offset decay time constant [s]')
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
