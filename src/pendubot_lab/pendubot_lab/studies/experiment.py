"""The thesis experiment's cases (figures 4.3-4.5) and what a run of one gives.

Each `Case` is one balance run from hanging: swing-up, catch, then the balance law with
its integrator mode and the disturbance. `run_in_process` gets its `Trajectory` from
`simulate`; `case_recording.run_on_graph` records the same run from the lockstep graph
(which equals it bit for bit). A recording's sample table and a `Trajectory` convert both
ways (`trajectory_from_table`, `table_from_trajectory`); `case_metrics` measures a run.
`experiment_runs` runs ensembles of the cases and writes the recordings, the figures and the
metrics (`run_experiment`, `run_sweep`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
import re

import numpy as np

from pendubot_controller.gains import gains_for
from pendubot_controller.law_api import law_parameters
from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import PHASES, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, Trajectory, simulate
from pendubot_lab.loop.ensemble import perturbed
from pendubot_lab.loop.graph_config import node_parameters
from pendubot_lab.loop.overrides import NO_OVERRIDES, Overrides
from pendubot_lab.recording.reading import STATE_COLUMN
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_lab.studies.metrics import balance_metrics
from pendubot_lab.studies.offset_decay import fitted_offset_time_constant
from pendubot_lab.studies.thesis import CONDITIONAL_PARAMETERS, THESIS_DISTURBANCE, THESIS_LAWS
from pendubot_model.model import NOMINAL
from pendubot_model.param_spec import number
from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV, SAMPLE_RATE_HZ
from pendubot_msgs_py.names import SIM_NODE
from pendubot_observer.high_gain_observer import DEFAULT_EPSILON

#: Called now and then with the simulated time [s] a run has done.
Progress = Callable[[float], None]
#: The conditional law's defaults of mu [-] and gamma [1/s] (the thesis's), as floats.
_CONDITIONAL_DEFAULTS = {name: spec.default for name, spec in CONDITIONAL_PARAMETERS.items()}
DEFAULT_MU = number(_CONDITIONAL_DEFAULTS, 'mu')
DEFAULT_GAMMA = number(_CONDITIONAL_DEFAULTS, 'gamma')


@dataclass(frozen=True)
class Case:
    """One run: ``key`` names its files; mode: the balance law's spec; mu [-], gamma
    [1/s] (the conditional law's parameters), disturbance [V], rate [Hz], encoder
    counts per revolution, observer epsilon [s]; run: the ensemble member (0: the
    unperturbed run; i > 0: start and encoder zero moved as `ensemble.perturbed` says);
    overrides: plant and controller settings on top (``--plant``/``--controller``)."""

    key: str
    label: str
    mode: str
    mu: float = DEFAULT_MU
    disturbance: float = 0.0
    rate: float = SAMPLE_RATE_HZ
    counts: int = ENCODER_COUNTS_PER_REV
    epsilon: float = DEFAULT_EPSILON
    run: int = 0
    overrides: Overrides = NO_OVERRIDES
    gamma: float = DEFAULT_GAMMA

    def settings(self) -> SupervisorSettings:
        """The supervisor's settings: the case's, then its overrides (the law's parameters
        among them from the start: a law may need one to be built, as ``policy`` its
        file); gamma goes to the law that runs if it declares gamma (ValueError if gamma
        is set and it does not)."""
        given = {'mu': self.mu, **self.overrides.law_values()}
        settings = self.overrides.settings(SupervisorSettings(
            integrator_mode=self.mode, disturbance_voltage=self.disturbance,
            law_params=law_params_of(self.mode, given)))
        declared = {p.name for p in law_parameters(settings.integrator_mode)}
        if 'gamma' not in declared:
            if self.gamma != DEFAULT_GAMMA:
                raise ValueError(f'law {settings.integrator_mode!r} has no parameter gamma')
            return settings
        if 'gamma' in dict(settings.law_params):
            return settings
        return replace(settings, law_params=settings.law_params + (('gamma', self.gamma),))

    def loop_config(self, duration: float) -> LoopConfig:
        """The in-process run of this case (and ensemble member)."""
        return perturbed(self.overrides.loop_config(LoopConfig(
            duration=duration, rate_hz=self.rate, supervisor=self.settings(),
            counts_per_rev=self.counts, epsilon=self.epsilon)), self.run)

    def graph_options(self, domain_id: int | None) -> GraphOptions:
        """The lockstep graph of the same run (start and encoder zero included)."""
        params = node_parameters(self.loop_config(1.0))
        params[SIM_NODE]['wait_for_recorders'] = 1
        return GraphOptions(clock='lockstep', rate=self.rate, domain_id=domain_id,
                            node_params=params)

    def target(self) -> tuple[float, float]:
        """The balance target (q1, q2) [rad] of the case's gains."""
        s = self.settings()
        return gains_for(s.gain_source, s.target_q1, NOMINAL).q_ref


#: The thesis's runs: the linear law without and with the disturbance, then each other law
#: of `thesis.THESIS_LAWS` with it.
THESIS_CASES = (
    Case('linear', 'linear, no disturbance', 'none'),
    *(Case('linear_dist' if key == 'none' else key, f'{label}, d = {THESIS_DISTURBANCE:g} V',
           spec, mu, THESIS_DISTURBANCE) for key, (label, spec, mu) in THESIS_LAWS.items()),
)


def law_case(spec: str) -> Case:
    """The case of the balance law ``spec`` (``--law``: the controller's integrator mode,
    passed on unchanged) under the thesis disturbance; its key (a file stem) is
    ``law_<spec>`` with every character but letters, digits, ``._-`` as ``_``."""
    return Case('law_' + re.sub(r'[^A-Za-z0-9._-]', '_', spec),
                f'{spec} (--law), d = {THESIS_DISTURBANCE:g} V', spec,
                disturbance=THESIS_DISTURBANCE)


#: figure stem -> (case keys, joint index 0 = q1 / 1 = q2, title); a case that is not a
#: thesis case (`law_case`) is drawn in every figure.
FIGURES = {
    'fig_4_3': (('linear', 'linear_dist', 'integral'), 0,
                'Figure 4.3: q1, linear without / with disturbance, integral'),
    'fig_4_4': (('integral', 'conditional_mu0.25', 'conditional_mu0.15'), 0,
                'Figure 4.4: q1, integral and conditional integrators'),
    'fig_4_5': (('integral', 'conditional_mu0.25', 'conditional_mu0.15'), 1,
                'Figure 4.5: q2, integral and conditional integrators'),
}
SWEEP_BASE = THESIS_CASES[3]
SWEEPABLE = ('mu', 'gamma', 'disturbance', 'rate', 'counts', 'epsilon')


# ------------------------------------------------------------------------ trajectories
def trajectory_from_table(table: dict[str, np.ndarray]) -> Trajectory:
    """A `Trajectory` from a `pendubot_lab.recording.reading.sample_table` (phase -1 where the
    recording has no controller_state of the sample)."""
    def stack(*keys: str) -> np.ndarray:
        return np.column_stack([table[k] for k in keys])
    phase = np.array([PHASES.index(p) if p else -1 for p in table['phase']], dtype=int)
    return Trajectory(table['t'], stack('q1', 'q1dot', 'q2', 'q2dot'), stack('y1', 'y2'),
                      stack('q1_hat', 'q1dot_hat', 'q2_hat', 'q2dot_hat'), table['voltage'],
                      table['applied'], table['u_law'], phase, table['sigma'], table['zeta'],
                      {k[len(STATE_COLUMN):]: v for k, v in table.items()
                       if k.startswith(STATE_COLUMN)})


def table_from_trajectory(traj: Trajectory) -> dict[str, np.ndarray]:
    """The `sample_table` columns of a `Trajectory` (for the CSV of an in-process run)."""
    cols = dict(zip(('q1', 'q1dot', 'q2', 'q2dot'), traj.x.T, strict=True))
    cols.update(zip(('q1_hat', 'q1dot_hat', 'q2_hat', 'q2dot_hat'), traj.xhat.T, strict=True))
    cols.update(t=traj.t, y1=traj.y[:, 0], y2=traj.y[:, 1], voltage=traj.voltage,
                applied=traj.applied, u_law=traj.u_law, sigma=traj.sigma, zeta=traj.zeta,
                phase=np.array([PHASES[i] for i in traj.phase], dtype=str))
    cols.update({STATE_COLUMN + name: v for name, v in traj.law_state.items()})
    return cols


# ---------------------------------------------------------------------------- running
def run_in_process(case: Case, duration: float, progress: Progress | None = None
                   ) -> Trajectory:
    """The case with the in-process loop `simulate`."""
    return simulate(case.loop_config(duration), progress=None if progress is None else
                    (lambda k, _n: progress(k / case.rate)))


# ---------------------------------------------------------------------------- results
def run_metrics(t: np.ndarray, q: np.ndarray, voltage: np.ndarray, catch: float | None,
                target: tuple[float, float]) -> dict[str, float | None]:
    """The metrics of one run: `balance_metrics` and ``offset_tau_s``, the time constant of
    its q1 offset's decay (`offset_decay.fitted_offset_time_constant`).

    t: (N,) [s]; q: (N, 2) true q1, q2 [rad]; voltage: (N,) command [V]; catch [s] or None;
    target: (q1, q2) [rad].
    """
    return balance_metrics(t, q[:, 0], q[:, 1], voltage, catch, target) | {
        'offset_tau_s': fitted_offset_time_constant(t, q[:, 0] - target[0], catch)}


def case_metrics(case: Case, traj: Trajectory) -> dict[str, float | None]:
    """`run_metrics` of a run (true angles, commanded voltage)."""
    return run_metrics(traj.t, traj.x[:, (0, 2)], traj.voltage, traj.catch_time(),
                       case.target())


def parse_sweep(spec: str) -> tuple[str, list[float]]:
    """``'mu=0.05,0.1'`` -> ``('mu', [0.05, 0.1])``; ValueError on a bad spec."""
    name, _, values = spec.partition('=')
    if name not in SWEEPABLE or not values:
        raise ValueError(f'sweep must be NAME=V1,V2,... with NAME in {SWEEPABLE}: {spec!r}')
    kind = int if name == 'counts' else float
    return name, [kind(v) for v in values.split(',')]
