"""A controller of one's own on the graph, as a user runs it: the example node of the docs
in place of the lab's controller (start_graph --controller-command), --restart, a node that
dies, commands that are refused, the host node's bits against the in-process loop, and the
thesis experiment with such a controller."""

from __future__ import annotations

import ast
from dataclasses import replace
import json
import math
import os
from pathlib import Path
import re
import shlex
import signal
import subprocess
import sys

import numpy as np
import pytest

from pendubot_controller.supervisor import PHASES
from pendubot_lab.loop.closed_loop import simulate
from pendubot_lab.recording.bag import csv_path_for
from pendubot_lab.recording.reading import read_csv
from pendubot_lab.studies.case_recording import run_on_graph
from pendubot_lab.studies.experiment_command import COMMAND_CASES
from pendubot_model.model import upright_error

from testkit.processes import alive, describe, drain, gone_within
from testkit.rig import ORPHAN_BUDGET, SCRIPT, node_pids, start
from testkit.waiting import read_until

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
INTERFACE = ROOT / 'docs' / 'interface.md'
EXAMPLE = ROOT / 'docs' / 'examples' / 'own_controller.py'
EXPERIMENT = ROOT / 'scripts' / 'experiment.py'
ALL_STOPPED = ("exit codes {'pendubot_sim': 0, 'pendubot_observer': 0, "
               "'pendubot_controller': 0}")
STATUS = re.compile(r't=\s*([\d.]+) s .* q1=\s*(-?[\d.]+) deg\s+q2=\s*(-?[\d.]+) deg')


def documented_example() -> str:
    """The code block of the section 'Your own controller' in docs/interface.md."""
    text = INTERFACE.read_text()
    section = text[text.index('## Your own controller'):]
    return section.split('```python\n', 1)[1].split('```', 1)[0]


@pytest.fixture
def example(tmp_path: Path) -> str:
    """The documented example, written to a file: the command that runs it."""
    path = tmp_path / 'my_controller.py'
    path.write_text(documented_example())
    return f'{shlex.quote(sys.executable)} {shlex.quote(str(path))}'


def status(line: str) -> tuple[float, float, float] | None:
    """(t [s], q1 [deg], q2 [deg]) of a status line, None for another line."""
    found = STATUS.search(line)
    return tuple(float(v) for v in found.groups()) if found else None


def status_from(proc: subprocess.Popen, t_min: float, timeout: float
                ) -> tuple[float, float, float]:
    """The first status of the starter's output at t >= t_min [s]."""
    return status(read_until(proc, lambda line: (status(line) or (-1.0,))[0] >= t_min,
                             timeout)[-1])


def test_the_example_in_the_docs_is_the_example_file() -> None:
    assert documented_example() == EXAMPLE.read_text()


def test_the_documented_example_runs_the_rig_in_place_of_the_lab_controller(
        example: str, tmp_path: Path) -> None:
    recording = tmp_path / 'run'
    proc = start('--clock', 'lockstep', '--duration', '4', '--record', str(recording),
                 '--controller-command', example)
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out
    assert 'stopped (duration reached)' in out and ALL_STOPPED in out, out
    pids = node_pids([out])
    assert set(pids) == {'pendubot_sim', 'pendubot_observer', 'pendubot_controller'}
    assert not [n for n, pid in pids.items() if alive(pid)], 'a node outlived the starter'
    shown = [s for s in map(status, out.splitlines()) if s]
    assert shown and shown[-1][0] > 3.0  # the status line showed the run going on
    table = read_csv(csv_path_for(recording))
    assert table['t'][0] == 0.0 and table['t'][-1] >= 4.0
    np.testing.assert_allclose(np.diff(table['t']), 0.002, atol=1e-9)  # every step from 0
    sent = table['voltage'][:-1]  # the node's commands, from motor_voltage
    assert not np.isnan(sent).any() and np.abs(sent).max() > 1.0
    np.testing.assert_array_equal(np.clip(sent, -10.0, 10.0), table['applied'][:-1])
    assert upright_error(table['q1'][-1], table['q2'][-1]) < math.radians(3.0)
    assert abs(table['q1'][-1] - math.radians(75.0)) < math.radians(3.0)


def test_restart_restarts_a_controller_of_ones_own_that_died(example: str) -> None:
    proc = start('--clock', 'lockstep', '--restart', '--controller-command', example)
    pids = node_pids(read_until(proc, r'started ', 60))
    balanced = r't=\s*[1-9][\d.]* s .* q1=\s*7\d\.\d+ deg'
    killed_at = status(read_until(proc, balanced, 120)[-1])[0]
    os.kill(pids['pendubot_controller'], signal.SIGKILL)
    lines = read_until(proc, r'pendubot_controller died \(exit code -9\); restarted it '
                             r'\(pid \d+, restart 1\)', 60)
    new_pid = int(re.search(r'restarted it \(pid (\d+)', lines[-1]).group(1))
    after = status_from(proc, killed_at + 3.0, 120)  # the loop goes on with the new node
    assert abs(after[1] - 75.0) < 5.0 and abs(after[2] - 15.0) < 5.0  # still balanced
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert not [pid for pid in (*pids.values(), new_pid) if alive(pid)]


def test_the_starter_exits_non_zero_when_a_controller_of_ones_own_dies(example: str) -> None:
    proc = start('--clock', 'lockstep', '--quiet', '--controller-command', example)
    pids = node_pids(read_until(proc, r'started ', 60))
    read_until(proc, r'lockstep loop closed', 120)
    os.kill(pids['pendubot_controller'], signal.SIGKILL)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 1, out
    assert "node(s) died: {'pendubot_controller': -9}" in out
    assert not [n for n, pid in pids.items() if alive(pid)]


#: [s] a program of one's own ends this long after its SIGTERM at the latest: how fast is
#: its own (the example, a plain rclpy node, took up to 1.7 s on a busy 2-core machine).
OWN_STOP_BUDGET = 5.0


def test_a_controller_of_ones_own_ends_with_a_sigkilled_starter(example: str) -> None:
    """The parent-death guard: the program gets SIGTERM when the starter dies."""
    proc = start('--clock', 'lockstep', '--quiet', '--controller-command', example)
    pids = node_pids(read_until(proc, r'started ', 60))
    read_until(proc, r'lockstep loop closed', 120)
    own = pids.pop('pendubot_controller')
    os.kill(proc.pid, signal.SIGKILL)
    drain(proc)
    took, left = gone_within(list(pids.values()), ORPHAN_BUDGET)
    assert not left, \
        f'still running {ORPHAN_BUDGET} s after the starter was killed: {describe(left)}'
    took, left = gone_within([own], OWN_STOP_BUDGET - took)
    assert not left, f'{describe(left)} still running {OWN_STOP_BUDGET} s after the kill'


def test_a_controller_that_ends_at_once_ends_the_run_with_an_error() -> None:
    command = f'{shlex.quote(sys.executable)} -c "raise SystemExit(3)"'
    proc = start('--clock', 'lockstep', '--quiet', '--controller-command', command)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "node(s) died: {'pendubot_controller': 3}" in out, out


@pytest.mark.parametrize('args, why', [
    (['--controller-command', 'no_such_program_of_mine --fast'],
     r"cannot be run: 'no_such_program_of_mine' not found beside .* or on PATH"),
    (['--controller-command', '/no/such/dir/controller'],
     'cannot be run: /no/such/dir/controller: no such executable file'),
    (['--controller-command', 'python no_such_controller.py'],
     "cannot be run: no such file 'no_such_controller.py'"),
    (['--controller-command', "python 'unclosed"], 'cannot be split into words'),
    (['--controller-command', ' '], 'names no program'),
    (['--controller-command', 'python -V', '--law', 'integral'],
     "--law integral: sets the lab's controller"),
    (['--controller-command', 'python -V', '--mode', 'integral'],  # --law's other name
     "--law integral: sets the lab's controller"),
    (['--controller-command', 'python -V', '--mu', '0.15'], "--mu 0.15: sets the lab's"),
])
def test_a_command_that_cannot_run_is_refused_before_anything_starts(args, why) -> None:
    done = subprocess.run([sys.executable, str(SCRIPT), '--clock', 'lockstep', *args],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('start_graph.py: error: '), done.stderr
    assert re.search(why, lines[0]), lines[0]
    assert 'started' not in done.stdout


def test_the_command_gets_the_ros_arguments_of_the_labs_controller() -> None:
    """Namespace, use_sim_time, the /clock remap of a namespaced lockstep rig, the
    disturbance and a -p for pendubot_controller (not checked against the lab's: it has no
    'gain'), as the program sees them; -p for the lab's other nodes is not its."""
    refused = subprocess.run([sys.executable, str(SCRIPT), '--', '-p',
                              'pendubot_controller:gain:=2.0'],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "has no parameter 'gain'" in refused.stderr
    command = f'{shlex.quote(sys.executable)} -c "import sys; print(sys.argv[1:])"'
    done = subprocess.run([sys.executable, str(SCRIPT), '--quiet', '--clock', 'lockstep',
                           '--namespace', 'rig7', '--disturbance', '-1.6',
                           '--controller-command', command, '--', '-p',
                           'pendubot_controller:gain:=2.0', '-p', 'pendubot_sim:rate_hz:=1000.0'],
                          capture_output=True, text=True, timeout=60)
    argv = next(line for line in done.stdout.splitlines() if line.startswith("['--ros-args'"))
    assert ast.literal_eval(argv) == ['--ros-args', '-p', 'use_sim_time:=true',
                          '-p', 'disturbance_voltage:=-1.6', '-r', '__ns:=/rig7',
                          '-r', '/clock:=clock', '-p', 'gain:=2.0'], argv
    assert "node(s) died: {'pendubot_controller': 0}" in done.stderr + done.stdout


def test_the_host_node_gives_the_in_process_bits(tmp_path: Path) -> None:
    """The same object on the lockstep graph (controller_host) and in-process: every
    recorded sample equal, with the disturbance added in balance on both."""
    spec = f'{EXAMPLE}:SwingUpBalance'
    case = replace(COMMAND_CASES[1], run=1)  # d = -1.6 V, a perturbed start
    duration = 3.0
    host = [sys.executable, '-m', 'pendubot_controller.controller_host', spec]
    graph = run_on_graph(case, duration, tmp_path / 'host', int(os.environ['ROS_DOMAIN_ID']),
                         command=host)
    twin = simulate(replace(case.loop_config(duration), controller=spec))
    for name in ('t', 'x', 'y', 'xhat', 'voltage'):
        np.testing.assert_array_equal(getattr(graph, name), getattr(twin, name), err_msg=name)
    np.testing.assert_array_equal(graph.applied[:-1], twin.applied[:-1])
    balance = twin.phase == PHASES.index('balance')
    assert balance.any()
    np.testing.assert_array_equal(twin.voltage[balance], twin.u_law[balance] - 1.6)


def run_experiment(command: str, out: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EXPERIMENT), '--controller-command', command,
                           '--output', str(out), '--runs', '1', '--duration', '2', *args],
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_the_experiment_runs_its_cases_on_the_graph_with_a_controller_of_ones_own(
        example: str, tmp_path: Path) -> None:
    done = run_experiment(example, tmp_path)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert 'no in-process twin' in done.stdout
    cases = json.loads((tmp_path / 'metrics.json').read_text())['cases']
    assert list(cases) == ['own controller, no disturbance', 'own controller, d = -1.6 V']
    for stats in cases.values():
        assert stats['runs'] == 1 and 0.5 < stats['catch_s']['median'] < 1.0
    for name in ('fig_own_q1.png', 'fig_own_q2.png', 'own.csv', 'own_dist.csv'):
        assert (tmp_path / name).stat().st_size > 0
    with_d, without = (read_csv(tmp_path / f'{k}.csv') for k in ('own_dist', 'own'))
    assert with_d['q1'][-1] - without['q1'][-1] > math.radians(5.0)  # the disturbance acted


@pytest.mark.slow
def test_the_experiment_stops_when_the_disturbance_cannot_reach_the_controller(
        tmp_path: Path) -> None:
    code = documented_example()
    deaf = '\n'.join(line for line in code.splitlines() if 'disturbance_voltage' not in line
                     and "if self.law.phase == 'balance':" not in line)
    path = tmp_path / 'deaf_controller.py'
    path.write_text(deaf)
    done = run_experiment(f'{shlex.quote(sys.executable)} {shlex.quote(str(path))}',
                          tmp_path / 'out', '--cases', 'own_dist')
    assert done.returncode == 1, done.stdout[-2000:] + done.stderr[-2000:]
    assert 'has no parameter disturbance_voltage' in done.stderr
