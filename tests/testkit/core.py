"""Shared helpers for the tests of the ROS-free core: cached closed-loop runs and analysis.

The lab experiment (docs/design.md) is run once per configuration and shared by every test
module through `lab_run` and `thesis_ensemble`, so the expensive 60 s runs are paid for
once per session. A quantised closed loop is sensitive to one ulp, so a claim about a
sensitive quantity is tested on the ensemble (median, or every run where the margin is
wide), not on one run.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache
import math

import numpy as np
from scipy.optimize import brentq

from pendubot_controller.gains import BalanceGains
from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import PHASES, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, Trajectory, simulate
from pendubot_lab.loop.ensemble import lab_executor, map_runs
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE

TARGET_Q1 = math.radians(75.0)
RATE_HZ = 500.0
BALANCE = PHASES.index('balance')
SETTLE = PHASES.index('settle')
SWING_UP = PHASES.index('swing_up')


#: Ensemble size of the shared thesis runs.
ENSEMBLE_RUNS = 8
#: (integrator mode, mu) of the cases with the disturbance -> thesis case key
CASE_KEYS = {('none', 0.25): 'linear_dist', ('integral', 0.25): 'integral',
             ('conditional', 0.25): 'conditional_mu0.25',
             ('conditional', 0.15): 'conditional_mu0.15'}


def _frozen(trajectory: Trajectory) -> Trajectory:
    for name in ('t', 'x', 'y', 'xhat', 'voltage', 'applied', 'u_law', 'phase', 'sigma',
                 'zeta'):
        getattr(trajectory, name).flags.writeable = False
    return trajectory


@cache
def thesis_ensemble(duration: float = 60.0, runs: int = ENSEMBLE_RUNS
                    ) -> dict[str, tuple[Trajectory, ...]]:
    """Every thesis case (key -> its runs 0..runs-1, see `ensemble.perturbed`), from a
    two-process pool. Cached: callers must not modify the returned arrays."""
    configs = [replace(c, run=i).loop_config(duration) for c in THESIS_CASES
               for i in range(runs)]
    with lab_executor(workers=2) as pool:
        trajectories = [_frozen(t) for t in map_runs(simulate, configs, pool)]
    return {c.key: tuple(trajectories[i * runs:(i + 1) * runs])
            for i, c in enumerate(THESIS_CASES)}


def lab_ensemble(mode: str, mu: float = 0.25) -> tuple[Trajectory, ...]:
    """The 60 s thesis runs of one law with d = -1.6 V (run 0 is `lab_run`)."""
    return thesis_ensemble()[CASE_KEYS[(mode, mu)]]


@cache
def lab_run(mode: str, mu: float = 0.25, duration: float = 60.0,
            ideal_sensing: bool = False) -> Trajectory:
    """The thesis experiment: swing up from hanging, balance at 75 deg with d = -1.6 V.

    500 Hz, 1250-count encoders and the eps = 8 ms observer, or (ideal_sensing) the exact
    state. Cached: callers must not modify the returned arrays.
    """
    if not ideal_sensing and duration == 60.0 and (mode, mu) in CASE_KEYS:
        return lab_ensemble(mode, mu)[0]
    settings = SupervisorSettings(integrator_mode=mode, disturbance_voltage=THESIS_DISTURBANCE,
                                  law_params=law_params_of(mode, {'mu': mu}))
    if ideal_sensing:
        config = LoopConfig(duration=duration, supervisor=settings, counts_per_rev=None,
                            epsilon=None)
    else:
        config = LoopConfig(duration=duration, supervisor=settings)
    return _frozen(simulate(config))


def moving_mean(t: np.ndarray, values: np.ndarray, window: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Trailing moving mean of values: (N,) over `window` [s] -> (end times, means)."""
    n = int(round(window / (t[1] - t[0])))
    c = np.cumsum(np.insert(np.asarray(values, dtype=float), 0, 0.0))
    return t[n - 1:], (c[n:] - c[:-n]) / n


def decay_time_constant(t: np.ndarray, values: np.ndarray) -> float:
    """Time constant [s] of a log-linear least-squares fit values ~ a exp(-t / tau)."""
    slope = np.polyfit(t, np.log(values), 1)[0]
    return -1.0 / slope


def none_mode_offset(gains: BalanceGains, disturbance: float, g0: float, th4: float) -> float:
    """Steady q1 error [rad] of u = -K e + u_e + d on the upright manifold.

    At rest with link 2 upright (q1 + q2 = pi/2, so e3 = -e1) link 2's equation holds by
    itself and link 1's reads -K1 e1 - K3 e3 + u_e + d = th4 g0 cos(q1).
    """
    K1, K3 = gains.K[0], gains.K[2]
    q1_ref = gains.q_ref[0]

    def residual(e1: float) -> float:
        return -K1 * e1 + K3 * e1 + gains.u_e + disturbance - th4 * g0 * math.cos(q1_ref + e1)

    return brentq(residual, -1.0, 1.5)


def phase_changes(trajectory: Trajectory) -> list[tuple[float, str]]:
    """[(time [s], phase entered)] for every phase change in the run, in order."""
    idx = np.flatnonzero(np.diff(trajectory.phase)) + 1
    return [(float(trajectory.t[i]), PHASES[trajectory.phase[i]]) for i in idx]
