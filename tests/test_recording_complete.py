"""Lockstep recordings are complete at any load, and several rigs record side by side.

The recorder reports its progress on ``recorder_progress`` and the lockstep sim never runs
more than ``recorder_window`` steps ahead of it, so a recorder starved of CPU slows the
loop instead of losing messages. These tests starve it on purpose: CPU hogs at twice the
core count beside the graph and the recorder tool, as a user runs them.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
import os
from pathlib import Path
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml

from pendubot_lab.recording.reading import read_messages, sample_table
from pendubot_lab.recording.recorder import metadata_key
from pendubot_lab.rig.launcher import GraphProcesses
from pendubot_lab.studies.case_recording import run_on_graph
from pendubot_lab.studies.experiment import THESIS_CASES, run_in_process
from pendubot_msgs_py.names import SIM_NODE
from pendubot_msgs_py.wire import header_stamp_ns

from testkit.rig import REPO_ROOT, domain_id

pytestmark = [pytest.mark.graph, pytest.mark.slow]

CASES = {c.key: c for c in THESIS_CASES}
SAMPLE_TOPICS = ('encoders', 'joint_states', 'motor_voltage', 'controller_state', 'true_state')


@contextmanager
def cpu_hogs(count: int) -> Iterator[None]:
    """``count`` processes that spin on the CPU, stopped (as a process group) at exit."""
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             start_new_session=True) for _ in range(count)]
    try:
        yield
    finally:
        for hog in hogs:
            os.killpg(hog.pid, signal.SIGKILL)
            hog.wait()


def record_tool(output: Path, namespace: str, duration: float) -> subprocess.Popen:
    """``scripts/record.py --sim-time`` on a rig's namespace, as docs/usage.md shows it."""
    return subprocess.Popen(
        [sys.executable, str(REPO_ROOT / 'scripts' / 'record.py'), '--output', str(output),
         '--duration', str(duration), '--namespace', namespace, '--sim-time', '--no-csv'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


def lockstep_rig(case, namespace: str):
    """The case's lockstep graph in ``namespace``, waiting for one recorder."""
    opts = case.graph_options(domain_id())
    opts.namespace = namespace
    assert opts.node_params[SIM_NODE]['wait_for_recorders'] == 1
    return GraphProcesses(opts, stdout=subprocess.DEVNULL)


def check_complete(bag: Path, namespace: str, case, duration: float) -> None:
    """Every sample topic holds every step from 0 on, 2 ms apart, equal to in-process."""
    n = int(round(duration * case.rate)) + 1
    stamps: dict[str, list[int]] = {t: [] for t in SAMPLE_TOPICS if t != 'motor_voltage'}
    counts: Counter[str] = Counter()
    for channel, _schema, msg in read_messages(bag):
        name = channel.topic
        if name.startswith(f'/{namespace}/'):
            topic = name.rsplit('/', 1)[-1]
            counts[topic] += 1
            if topic in stamps and topic != 'controller_state':
                stamps[topic].append(header_stamp_ns(msg.data))
        else:
            assert name == '/diagnostics', f'{name} crossed into the recording of {namespace}'
    for topic in SAMPLE_TOPICS:
        assert counts[topic] >= n - (topic == 'motor_voltage'), (topic, counts[topic], n)
    for topic, values in stamps.items():
        if topic == 'controller_state':
            continue
        steps = np.diff(np.array(values[:n]))
        assert values[0] == 0 and (steps == 2_000_000).all(), topic
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    custom = metadata['rosbag2_bagfile_information']['custom_data']
    assert all(custom[metadata_key(t)] == '0' for t in SAMPLE_TOPICS), custom
    table = sample_table(bag, f'/{namespace}', duration=duration)
    ref = run_in_process(case, duration)
    assert len(table['t']) == n
    np.testing.assert_array_equal(np.column_stack([table[k] for k in ('q1', 'q1dot', 'q2',
                                                                      'q2dot')]), ref.x)
    np.testing.assert_array_equal(np.column_stack([table['y1'], table['y2']]), ref.y)
    np.testing.assert_array_equal(table['voltage'], ref.voltage)


def test_a_lockstep_recording_is_complete_beside_cpu_hogs(tmp_path: Path) -> None:
    case, duration = CASES['conditional_mu0.25'], 5.0
    with cpu_hogs(2 * (os.cpu_count() or 2)):
        graph = lockstep_rig(case, 'loaded')
        graph.start()
        try:
            recorder = record_tool(tmp_path / 'run', '/loaded', duration)
            out, _ = recorder.communicate(timeout=600)
        finally:
            graph.stop()
    assert recorder.returncode == 0, out
    assert 'lost: encoders 0, joint_states 0, motor_voltage 0, controller_state 0, ' \
        'true_state 0' in out, out
    check_complete(tmp_path / 'run', 'loaded', case, duration)


def test_three_rigs_record_at_once_each_equal_to_its_twin(tmp_path: Path) -> None:
    """Three ensemble members (different starts) in three namespaces of one domain."""
    duration = 4.0
    members = [replace(CASES['integral'], run=i) for i in range(3)]
    names = [f'rig{i}' for i in range(3)]
    graphs = [lockstep_rig(m, name) for m, name in zip(members, names, strict=True)]
    recorders = []
    try:
        for graph, name in zip(graphs, names, strict=True):
            graph.start()
            recorders.append(record_tool(tmp_path / name, f'/{name}', duration))
        outputs = [r.communicate(timeout=600)[0] for r in recorders]
    finally:
        for graph in graphs:
            graph.stop()
    for recorder, out in zip(recorders, outputs, strict=True):
        assert recorder.returncode == 0, out
    for member, name in zip(members, names, strict=True):
        check_complete(tmp_path / name, name, member, duration)


@pytest.mark.parametrize('case_key', ['integral'])
def test_a_60_s_experiment_graph_run_completes_and_equals_in_process(
        case_key: str, tmp_path: Path) -> None:
    """The thesis experiment's graph run as `run_experiment` records it, 60 s long."""
    case = CASES[case_key]
    recorded = run_on_graph(case, 60.0, tmp_path / case_key, domain_id())
    ref = run_in_process(case, 60.0)
    assert len(recorded.t) == len(ref.t)
    for recorded_values, ref_values in ((recorded.x, ref.x), (recorded.y, ref.y),
                                        (recorded.xhat, ref.xhat),
                                        (recorded.voltage, ref.voltage)):
        np.testing.assert_array_equal(recorded_values, ref_values)


def start_graph(*options: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(REPO_ROOT / 'scripts' / 'start_graph.py'), '--clock', 'lockstep',
         '--mode', 'conditional', '--mu', '0.25', '--disturbance', '-1.6', '--quiet',
         '--domain-id', str(domain_id()), *options],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


def test_start_graph_record_holds_every_step_from_0(tmp_path: Path) -> None:
    duration = 3.0
    starter = start_graph('--namespace', 'started', '--duration', str(duration), '--record',
                          str(tmp_path / 'run'))
    out, _ = starter.communicate(timeout=300)
    assert starter.returncode == 0, out
    assert 'recorder: stopped' in out and 'lost: encoders 0' in out, out
    check_complete(tmp_path / 'run', 'started', CASES['conditional_mu0.25'], duration)


def test_a_recorder_started_before_the_rig_records_it_from_step_0(tmp_path: Path) -> None:
    """The recipe of docs/usage.md the other way round: the recorder first, then the rig
    with ``-p pendubot_sim:wait_for_recorders:=1`` in a namespace."""
    duration = 3.0
    recorder = record_tool(tmp_path / 'run', '/later', duration)
    starter = start_graph('--namespace', 'later', '--', '-p',
                          'pendubot_sim:wait_for_recorders:=1')
    try:
        out, _ = recorder.communicate(timeout=300)
    finally:
        starter.send_signal(signal.SIGINT)
        starter.communicate(timeout=60)
    assert recorder.returncode == 0, out
    check_complete(tmp_path / 'run', 'later', CASES['conditional_mu0.25'], duration)
