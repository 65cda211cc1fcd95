"""A case recorded from the running graph: the lockstep graph with a recorder in this process.

`record_case` starts the case's three node processes in lockstep on their own domain
(localhost only) with a `Recorder` in this process and records ``duration`` seconds of
simulated time to a bag; `run_on_graph` does that, reads the recording back as a
`Trajectory` (`experiment.trajectory_from_table`), checks that it is complete and writes
its CSV. A controller of one's own may stand in for the lab's (`own_controller_options`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
import os
from pathlib import Path
import shlex
import subprocess
import time

import numpy as np
import rclpy
from rclpy.context import Context

from pendubot_lab.loop.closed_loop import Trajectory
from pendubot_lab.recording.bag import csv_path_for
from pendubot_lab.recording.bag_writer import open_writer
from pendubot_lab.recording.reading import sample_table, with_commands, write_csv
from pendubot_lab.recording.recorder import RECORDED_TOPICS, Recorder
from pendubot_lab.rig.launcher import GraphOptions, GraphProcesses
from pendubot_lab.studies.experiment import Case, Progress, trajectory_from_table
from pendubot_model.model import NOMINAL
from pendubot_model.run_defaults import sample_period_ns
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.node_tools import make_executor, spin_slice

#: The topics with one message per sample that a graph run records complete.
SAMPLE_TOPICS_RECORDED: tuple[str, ...] = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, TRUE_STATE_TOPIC,
                                           CONTROLLER_STATE_TOPIC)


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
