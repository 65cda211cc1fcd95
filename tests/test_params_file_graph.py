"""Parameter files on the real rig: ``param_tool.py dump`` writes the rig's parameters in
ROS's layout, and ``start_graph.py -- --params-file`` of that file starts the same rig
(every parameter of every node the same, the clock and the law taken from the file); a
value out of range in a file is refused before any node starts, naming the node, the
parameter and the reason."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest
import yaml

from testkit.processes import stop_group
from testkit.rig import REPO_ROOT, SCRIPT, domain_id, start
from testkit.waiting import read_until

pytestmark = pytest.mark.graph

PARAM_TOOL = REPO_ROOT / 'scripts' / 'param_tool.py'


def dump(output: Path) -> dict:
    done = subprocess.run([sys.executable, str(PARAM_TOOL), '--domain-id', str(domain_id()),
                           '--timeout', '30', 'dump', '--output', str(output)],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    return yaml.safe_load(output.read_text())


def dump_of_rig(output: Path, *args: str) -> dict:
    starter = start('--quiet', '--domain-id', str(domain_id()), *args)
    try:
        read_until(starter, r'started ', 60)
        return dump(output)
    finally:
        stop_group(starter)


@pytest.mark.slow
def test_a_dump_loads_back_and_reproduces_the_rig(tmp_path: Path) -> None:
    first = dump_of_rig(tmp_path / 'rig.yaml', '--clock', 'lockstep', '--law', 'integral',
                        '--disturbance', '-1.6', '--', '-p', 'pendubot_sim:hidden_torque:=0.3',
                        '-p', 'pendubot_observer:epsilon:=0.01')
    assert set(first) == {'/pendubot_sim', '/pendubot_observer', '/pendubot_controller'}
    sim = first['/pendubot_sim']['ros__parameters']
    assert (sim['clock_mode'], sim['hidden_torque']) == ('lockstep', 0.3)
    controller = first['/pendubot_controller']['ros__parameters']
    assert (controller['integrator_mode'], controller['disturbance_voltage']) == ('integral',
                                                                                 -1.6)
    # the file alone: no --clock, --law or --disturbance
    again = dump_of_rig(tmp_path / 'again.yaml', '--', '--params-file',
                        str(tmp_path / 'rig.yaml'))
    assert again == first


def test_a_value_out_of_range_in_a_file_is_refused_and_no_node_starts(tmp_path: Path) -> None:
    rig = tmp_path / 'rig.yaml'
    rig.write_text('pendubot_sim:\n  ros__parameters:\n    rate_hz: 20000.0\n'
                   'pendubot_controller:\n  ros__parameters:\n    integrator_mode: integral\n')
    done = subprocess.run([sys.executable, str(SCRIPT), '--domain-id', str(domain_id()), '--',
                           '--params-file', str(rig)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == (
        f'start_graph.py: error: --params-file {rig}: pendubot_sim: rate_hz 20000.0: must be '
        'in 50..5000 Hz')
    assert 'started' not in done.stdout
