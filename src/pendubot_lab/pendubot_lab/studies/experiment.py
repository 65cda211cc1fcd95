"""The thesis experiment (figures 4.3-4.5), from the running graph or in-process.

Each `Case` is one balance run from hanging: swing-up, catch, then the balance law with
its integrator mode and the disturbance. `run_on_graph` starts the three node processes in
lockstep on their own domain (localhost only) with a `Recorder` in this process, records
``duration`` seconds of simulated time to the bag directory ``<key>`` and reads it back as a
`Trajectory`; `run_in_process` gets the same trajectory from `simulate` (the lockstep
graph equals it bit for bit). `run_experiment` runs the cases one after another and writes
the recordings (MCAP + CSV), the figures and ``metrics.md``/``metrics.json``;
`run_sweep` runs the conditional case over values of one setting.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
import os
from pathlib import Path
import re
import shlex
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.context import Context

from pendubot_controller.gains import gains_for
from pendubot_controller.law_api import law_parameters
from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import PHASES, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, Trajectory, simulate
from pendubot_lab.loop.ensemble import perturbed
from pendubot_lab.loop.graph_config import node_parameters
from pendubot_lab.loop.overrides import NO_OVERRIDES, Overrides
from pendubot_lab.recording.bag import csv_path_for
from pendubot_lab.recording.bag_writer import open_writer
from pendubot_lab.recording.reading import STATE_COLUMN, sample_table, with_commands, write_csv
from pendubot_lab.recording.recorder import RECORDED_TOPICS, Recorder
from pendubot_lab.rig.launcher import GraphOptions, GraphProcesses
from pendubot_lab.studies.metrics import balance_metrics
from pendubot_lab.studies.offset_decay import fitted_offset_time_constant
from pendubot_lab.studies.thesis import CONDITIONAL_PARAMETERS, THESIS_DISTURBANCE, THESIS_LAWS
from pendubot_model.model import NOMINAL
from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV, SAMPLE_RATE_HZ, sample_period_ns
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    SIM_NODE,
    TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.node_tools import make_executor, spin_slice
from pendubot_observer.high_gain_observer import DEFAULT_EPSILON

#: The topics with one message per sample that a graph run records complete.
SAMPLE_TOPICS_RECORDED = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, TRUE_STATE_TOPIC,
                          CONTROLLER_STATE_TOPIC)
Progress = Callable[[float], None]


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
    mu: float = CONDITIONAL_PARAMETERS['mu'].default
    disturbance: float = 0.0
    rate: float = SAMPLE_RATE_HZ
    counts: int = ENCODER_COUNTS_PER_REV
    epsilon: float = DEFAULT_EPSILON
    run: int = 0
    overrides: Overrides = NO_OVERRIDES
    gamma: float = CONDITIONAL_PARAMETERS['gamma'].default

    def settings(self) -> SupervisorSettings:
        """The supervisor's settings: the case's, then its overrides; gamma goes to the
        law that runs if it declares gamma (ValueError if gamma is set and it does not)."""
        settings = self.overrides.settings(SupervisorSettings(
            integrator_mode=self.mode, disturbance_voltage=self.disturbance,
            law_params=law_params_of(self.mode, {'mu': self.mu})))
        declared = {p.name for p in law_parameters(settings.integrator_mode)}
        if 'gamma' not in declared:
            if self.gamma != CONDITIONAL_PARAMETERS['gamma'].default:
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
        return tuple(gains_for(s.gain_source, s.target_q1, NOMINAL).q_ref)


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


def commands_applied(traj: Trajectory, limit: float = NOMINAL.voltage_limit) -> bool:
    """Whether every command was applied as sent (clipped at ``limit`` [V]), as far as the
    recorded ``encoders`` show it (``applied`` is nan where one is missing).

    False when the lockstep sim applied 0 V for an unanswered step (its watchdog).
    """
    sent = np.clip(traj.voltage[:-1], -limit, limit)
    known = ~np.isnan(traj.applied[:-1])
    return bool(np.array_equal(sent[known], traj.applied[:-1][known]))


def missing_samples(traj: Trajectory) -> dict[str, int]:
    """Samples of a recording without their ``encoders`` / ``joint_states`` message."""
    return {'encoders': int(np.count_nonzero(np.isnan(traj.y[:, 0]))),
            'joint_states': int(np.count_nonzero(np.isnan(traj.xhat[:, 0])))}


# ---------------------------------------------------------------------------- running
def run_in_process(case: Case, duration: float, progress: Progress | None = None
                   ) -> Trajectory:
    """The case with the in-process loop `simulate`."""
    return simulate(case.loop_config(duration), progress=None if progress is None else
                    (lambda k, _n: progress(k / case.rate)))


def own_controller_options(opts: GraphOptions, command: Sequence[str],
                           disturbance: float) -> GraphOptions:
    """``opts`` with the program ``command`` in place of the lab's controller, which gets
    none of the lab controller's parameters but the disturbance ``disturbance_voltage``
    [V] (when not 0, the node adds it: docs/interface.md#your-own-controller)."""
    params = {node: values for node, values in opts.node_params.items()
              if node != CONTROLLER_NODE}
    if disturbance:
        params[CONTROLLER_NODE] = {'disturbance_voltage': float(disturbance)}
    return replace(opts, node_params=params, controller_command=list(command))


def record_case(case: Case, duration: float, mcap_path: Path | str, domain_id: int,
                progress: Progress | None = None, timeout: float = 60.0,
                log: Path | None = None, command: Sequence[str] | None = None,
                on_answer: Callable[[Recorder], None] | None = None) -> None:
    """Start the case's lockstep graph with a `Recorder` in this process; record until
    ``true_state`` and ``controller_state`` have ``duration`` seconds of samples (from
    step 0; every other message of those samples was published before them), then stop
    the graph and close the file. Raises if a node dies or after ``timeout`` wall seconds.
    ``command``: a controller of one's own in place of the lab's (`own_controller_options`;
    ``controller_state`` is then not recorded); ``on_answer(recorder)`` is called once the
    first ``motor_voltage`` is recorded (a check of that controller; it may raise).
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    n = int(round(duration / (sample_period_ns(case.rate) * 1e-9))) + 1
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    writer = recorder = executor = graph = None
    log_file = open(log, 'a') if log else None  # closed below
    opts, topics, wanted = case.graph_options(domain_id), RECORDED_TOPICS, SAMPLE_TOPICS_RECORDED
    metadata = {**asdict(case), 'duration': duration}
    if command is not None:
        opts = own_controller_options(opts, command, case.disturbance)
        topics = tuple(tm for tm in topics if tm[0] != CONTROLLER_STATE_TOPIC)
        wanted = tuple(t for t in wanted if t != CONTROLLER_STATE_TOPIC)
        metadata['controller_command'] = shlex.join(command)
    try:
        writer = open_writer(mcap_path, metadata=metadata)
        recorder = Recorder(writer, context=context, sim_time=True, topics=topics)
        executor = make_executor(context=context)
        executor.add_node(recorder)
        graph = GraphProcesses(opts, stdout=log_file.fileno() if log_file else subprocess.DEVNULL)
        graph.start()
        deadline = time.monotonic() + timeout
        next_check = 0.0
        commands = n - 1 if command is None else n  # the last is in controller_state
        while (min(recorder.counts[t] for t in wanted) < n
               or recorder.counts[MOTOR_VOLTAGE_TOPIC] < commands):
            spin_slice(executor, 0.1)
            if on_answer is not None and recorder.counts[MOTOR_VOLTAGE_TOPIC]:
                on_answer(recorder)
                on_answer = None
            now = time.monotonic()
            if now < next_check:
                continue
            next_check = now + 0.25
            if graph.dead():
                raise RuntimeError(f'{case.key}: node(s) died: {graph.dead()}')
            if now > deadline:
                raise TimeoutError(f'{case.key}: {recorder.sim_time():.1f} of {duration} s '
                                   f'recorded after {timeout:.0f} s')
            if progress is not None:
                progress(recorder.sim_time())
    finally:
        if graph is not None:
            graph.stop()
        if executor is not None:
            end = time.monotonic() + 0.3
            while time.monotonic() < end:  # what the graph sent before it stopped
                spin_slice(executor, 0.05)
            executor.shutdown()
        if recorder is not None:
            recorder.destroy_node()
        if writer is not None:
            writer.close()
        rclpy.shutdown(context=context)
        if log_file:
            log_file.close()


def run_on_graph(case: Case, duration: float, mcap_path: Path | str, domain_id: int,
                 progress: Progress | None = None, timeout: float | None = None,
                 log: Path | None = None, command: Sequence[str] | None = None,
                 on_answer: Callable[[Recorder], None] | None = None) -> Trajectory:
    """Record the case from the lockstep graph to ``mcap_path`` (and its ``.csv``).

    ``mcap_path``: a bag directory, or a single ``.mcap`` file (`bag_writer.open_writer`).
    ``command``, ``on_answer``: a controller of one's own (`record_case`); its voltage is
    taken from ``motor_voltage`` (`recording.with_commands`), u_law, sigma and zeta are
    nan and the phase is none (-1).

    The sim waits for the recorder before step 0 and never runs far ahead of it, so the
    recording is complete at any load: a run with a sample or a message missing, or where
    a command was not applied as sent (the sim's watchdog), raises RuntimeError, which
    means a fault, not a slow machine. ``timeout``: wall seconds (default 30 + 5 x
    duration).
    """
    mcap_path = Path(mcap_path)
    n = int(round(duration / (sample_period_ns(case.rate) * 1e-9))) + 1
    if log is not None:
        log.write_text('')  # the nodes' output goes here
    record_case(case, duration, mcap_path, domain_id, progress,
                30.0 + 5.0 * duration if timeout is None else timeout, log, command, on_answer)
    table = sample_table(mcap_path, duration=duration)
    if command is not None:
        table = with_commands(table, mcap_path)
    traj = trajectory_from_table(table)
    lost = {k: v for k, v in missing_samples(traj).items() if v}
    why = (f'{len(traj.t)} of {n} true_state samples from step 0' if len(traj.t) != n
           else f"{'controller_state' if command is None else 'motor_voltage'} incomplete"
           if np.isnan(traj.voltage).any()
           else f'samples missing from the recording: {lost}' if lost
           else None if commands_applied(traj)
           else 'a command was not applied as sent (sim watchdog)')
    if why is not None:
        raise RuntimeError(f'{case.key}: incomplete graph run: {why}')
    write_csv(table, csv_path_for(mcap_path))
    return traj


#: [s of wall clock per s of simulated time] a lockstep graph run's pace guessed before one
#: has been measured (about 1.3 on a 2-core machine with the recorder attached).
GRAPH_PACE_GUESS = 1.5


def format_left(seconds: float) -> str:
    """``'~1 min 05 s left'`` (``'~12 s left'``)."""
    seconds = max(0, int(round(seconds)))
    return f'~{seconds // 60} min {seconds % 60:02d} s left' if seconds >= 60 \
        else f'~{seconds} s left'


class ProgressBar:
    """A plain-text progress bar over an ensemble's runs, in-process ones first, then the
    graph runs, filled by the share of the time (spent and estimated) done, with the
    estimate of the time left:
    ``[#####-----] 40/80 in-process, 0/5 graph  conditional #0 graph  31.0/60 s  ~3 min 10 s
    left``. The estimate extrapolates the pace measured so far (a guess,
    `GRAPH_PACE_GUESS`, for graph runs before the first has shown its pace)."""

    def __init__(self, total: int, duration: float, width: int = 30,
                 graph_runs: int = 0) -> None:
        self.total, self.duration, self.width, self.graph_runs = (total, duration, width,
                                                                  graph_runs)
        self.done = 0
        self.graph_done = 0
        self.name = ''
        self._last = 0.0
        self._sim_time = 0.0
        self._started = time.monotonic()
        self._graph_started: float | None = None
        self.tty = sys.stdout.isatty()

    def start(self, name: str) -> None:
        self.name = name
        self._sim_time = 0.0
        if self.done == self.total and self._graph_started is None:
            self._graph_started = time.monotonic()
        self.show(0.0, force=True)

    def seconds_left(self) -> float | None:
        """Estimated wall seconds until every run is done (None: nothing to go by yet)."""
        now = time.monotonic()
        graph_sim_left = (self.graph_runs - self.graph_done) * self.duration - self._sim_time
        if self._graph_started is None:
            if self.done == 0:
                return None
            per_run = (now - self._started) / self.done
            return (self.total - self.done) * per_run + graph_sim_left * GRAPH_PACE_GUESS
        graph_sim_done = self.graph_done * self.duration + self._sim_time
        pace = ((now - self._graph_started) / graph_sim_done if graph_sim_done > 1.0
                else GRAPH_PACE_GUESS)
        return graph_sim_left * pace

    def show(self, sim_time: float, force: bool = False, status: str = '') -> None:
        self._sim_time = sim_time
        now = time.monotonic()
        if not force and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        left = self.seconds_left()
        elapsed = now - self._started
        frac = (elapsed / (elapsed + left) if left is not None and elapsed + left > 0
                else (self.done + self.graph_done) / (self.total + self.graph_runs))
        filled = int(round(frac * self.width))
        status = status or (f'{sim_time:6.1f}/{self.duration:g} s'
                            if self._graph_started is not None else '')
        graph = f', {self.graph_done}/{self.graph_runs} graph' if self.graph_runs else ''
        line = (f"[{'#' * filled}{'-' * (self.width - filled)}] {self.done}/{self.total} "
                f'in-process{graph}  {self.name:20s} {status}'
                f"{'  ' + format_left(left) if left is not None else ''}")
        print(line.ljust(79), end='\r' if self.tty else '\n', flush=True)

    def finish_one(self) -> None:
        """An in-process run is done."""
        self.done += 1
        self.show(0.0, force=self.done == self.total or self.tty)
        self._end_line()

    def finish_graph_run(self) -> None:
        self.graph_done += 1
        self._sim_time = 0.0
        self.show(0.0, force=True, status='done')
        self._end_line()

    def _end_line(self) -> None:
        if self.done == self.total and self.graph_done == self.graph_runs and self.tty:
            print(flush=True)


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
