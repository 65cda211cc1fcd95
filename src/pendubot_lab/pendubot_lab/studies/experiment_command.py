"""The thesis experiment with a controller of one's own, a program run on the graph.

``experiment --controller-command 'CMD'`` runs the experiment's runs with CMD in place of
the lab's controller node (`launcher.GraphOptions.controller_command`). Of the thesis's
five cases only the disturbance reaches such a controller (the integrator modes and mu are
the lab controller's), so there are two cases, `COMMAND_CASES`: without a disturbance and
with the thesis's d = -1.6 V. Each is an ensemble of ``runs`` runs (run 0 unperturbed, the
others with the start and the encoder zero moved within a count, `ensemble.perturbed`),
every one on the lockstep graph and recorded: a program of one's own has no in-process
twin, so nothing is checked against one, and the figures and metrics say so.

The disturbance reaches the program as the thesis's does its own controller: as the
software's own. The program is started with ``-p disturbance_voltage:=-1.6`` (the lab
controller's parameter) and adds it to its command (in balance, as the lab's controller
does; the observer then sees it in the applied voltage). A program that has no such
parameter would run the case without the disturbance, so the case's first command makes
the experiment look at the parameters of the node that sent it (its parameter services)
and stop with the reason if ``disturbance_voltage`` is not among them
(`check_declares_disturbance`). A torque the program cannot know of is the sim's
``hidden_torque`` (``--plant hidden_torque=V``, unknown to the observer too).

A program publishes no phase, so the catch of such a run, from which the metrics count,
is the first sample at which the true arm is within the supervisor's catch window
(0.3 rad) of the target (`catch_of_true_state`). Files as for the lab's experiment
(`experiment_runs`): ``<key>/`` and ``<key>.csv`` (run 0), ``<key>_ensemble.npz``,
``metrics.md``/``.json`` and the figures ``fig_own_q1.png``, ``fig_own_q2.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
import shlex
import shutil

import numpy as np
from rclpy.node import Node

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.progress_bar import ProgressBar
from pendubot_lab.recording.bag import csv_path_for
from pendubot_lab.recording.recorder import Recorder
from pendubot_lab.rig.isolation import claim_free_domain_id
from pendubot_lab.rig.param_client import ParamClient, ParamClientError
from pendubot_lab.studies.case_recording import run_on_graph
from pendubot_lab.studies.experiment import THESIS_DISTURBANCE, Case
from pendubot_lab.studies.experiment_runs import (
    CaseEnsemble,
    RunOutcome,
    comparable_digest,
    members,
    whole_run,
)
from pendubot_lab.studies.figures import plot_cases, write_report
from pendubot_model.model import link2_tilt, wrap_angle
from pendubot_msgs_py.names import MOTOR_VOLTAGE_TOPIC

#: The cases a controller of one's own runs: the thesis's without and with its disturbance.
COMMAND_CASES = (
    Case('own', 'own controller, no disturbance', 'none'),
    Case('own_dist', f'own controller, d = {THESIS_DISTURBANCE:g} V', 'none',
         disturbance=THESIS_DISTURBANCE),
)
#: figure stem -> joint index (0: q1, 1: q2)
COMMAND_FIGURES = {'fig_own_q1': 0, 'fig_own_q2': 1}
#: [rad] the catch window of `catch_of_true_state`, the supervisor's.
CATCH_WINDOW = SupervisorSettings.catch_window


def catch_of_true_state(t: np.ndarray, x: np.ndarray, target: tuple[float, float],
                        window: float = CATCH_WINDOW) -> float | None:
    """The first time [s] at which |q1 - q1_ref| and link 2's distance from upright are
    both below ``window`` [rad] (wrapped), None if never: t (N,) [s], x (N, 4) the true
    state [rad, rad/s], target (q1, q2) [rad]."""
    near = [abs(wrap_angle(q1 - target[0])) < window and abs(link2_tilt(q1, q2)) < window
            for q1, q2 in x[:, (0, 2)]]
    return float(t[near.index(True)]) if True in near else None


def check_declares_disturbance(recorder: Recorder) -> None:
    """RuntimeError unless every node that publishes ``motor_voltage`` in the recorder's
    rig has a parameter ``disturbance_voltage`` (asked through its parameter services)."""
    topic = recorder.resolve_topic_name(MOTOR_VOLTAGE_TOPIC)
    names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
             for i in recorder.get_publishers_info_by_topic(topic)]
    probe = Node('pendubot_experiment_probe', context=recorder.context,
                 namespace=recorder.get_namespace())
    try:
        for name in names:
            client = ParamClient(probe, name, timeout=5.0)
            try:
                declared = 'disturbance_voltage' in client.list()
            except ParamClientError as err:
                raise RuntimeError(f'cannot tell whether {name} takes the disturbance: '
                                   f'{err}') from err
            finally:
                client.destroy()
            if not declared:
                raise RuntimeError(
                    f'the controller {name} has no parameter disturbance_voltage, so the '
                    'disturbance cannot reach it: declare it and add it to the command '
                    '(docs/interface.md#your-own-controller), or run --cases own')
    finally:
        probe.destroy_node()


def run_command_ensembles(command: Sequence[str], cases: Sequence[Case], duration: float,
                          runs: int, out_dir: Path, domain_id: int | None = None
                          ) -> dict[str, CaseEnsemble]:
    """Every member of every case on the lockstep graph with ``command`` as the
    controller, recorded to ``out_dir`` (run 0's bag and CSV kept); the ensembles by key."""
    jobs = [m for case in cases for m in members(case, runs)]
    domain_id = claim_free_domain_id() if domain_id is None else domain_id
    bar = ProgressBar(0, duration, graph_runs=len(jobs))
    outcomes: dict[str, list[RunOutcome]] = {case.key: [] for case in cases}
    for member in jobs:
        bar.start(f'{member.key} #{member.run} graph')
        stem = member.key if member.run == 0 else f'{member.key}_run{member.run}'
        path = out_dir / stem
        traj = run_on_graph(member, duration, path, domain_id, bar.show,
                            log=out_dir / f'{member.key}.log', command=command,
                            on_answer=check_declares_disturbance if member.disturbance
                            else None)
        catch = catch_of_true_state(traj.t, traj.x, member.target())
        outcomes[member.key].append(RunOutcome(
            traj.x[:, (0, 2)].copy(), traj.voltage.copy(), catch, comparable_digest(traj),
            traj if member.run == 0 else None))
        if member.run:  # keep run 0's recording; the ensemble file keeps the rest
            shutil.rmtree(path)
            csv_path_for(path).unlink(missing_ok=True)
        bar.finish_graph_run()
    ensembles = {}
    for case in cases:
        mine = outcomes[case.key]
        ensembles[case.key] = CaseEnsemble(case, whole_run(mine[0]).t, mine)
        ensembles[case.key].save(out_dir / f'{case.key}_ensemble.npz')
    return ensembles


def run_command_experiment(command: Sequence[str], out_dir: Path | str,
                           duration: float = 60.0, cases: Sequence[Case] = COMMAND_CASES,
                           runs: int = 16, reuse: bool = False,
                           domain_id: int | None = None) -> dict[str, dict]:
    """Run ``cases`` with the program ``command`` as the controller (or, ``reuse``, redraw
    them from the saved runs); write the figures and metrics; the statistics per key."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    who = shlex.join(command)
    if reuse:
        ensembles = {c.key: CaseEnsemble.load(c, out_dir / f'{c.key}_ensemble.npz')
                     for c in cases}
        runs = len(next(iter(ensembles.values())).outcomes)
    else:
        ensembles = run_command_ensembles(command, cases, duration, runs, out_dir, domain_id)
    origin = (f'every run from the lockstep graph with the controller {who} (a program of '
              "one's own: no in-process twin)")
    target = cases[0].target()
    short = who if len(who) <= 70 else who[:67] + '...'
    for stem, joint in COMMAND_FIGURES.items():
        plot_cases(out_dir / f'{stem}.png',
                   [ensembles[c.key].band(joint, c.label) for c in cases], joint,
                   target[joint], f'q{joint + 1} with the controller {short}\nevery run from '
                   "the lockstep graph (a program of one's own: no in-process twin)")
    stats = {c.key: ensembles[c.key].statistics() for c in cases}
    source = (f'{duration:g} s of simulated time per run, {runs} run(s) per case (run 0 '
              'unperturbed, the others with the start and the encoder zero moved within one '
              f'count): {origin}; the disturbance passed to it as disturbance_voltage; the '
              'catch is the first sample with the true arm within 0.3 rad of the target; '
              'metrics of the true angles, median [p5, p95] over the runs.')
    write_report(out_dir, [(c.label, stats[c.key]) for c in cases],
                 "Metrics of the thesis experiment with a controller of one's own", source)
    return stats


def command_cases(keys: Sequence[str], base: Sequence[Case] = COMMAND_CASES) -> list[Case]:
    """The `COMMAND_CASES` of ``keys``, in their order (KeyError for an unknown key)."""
    by_key = {c.key: c for c in base}
    return [by_key[k] for k in keys]
