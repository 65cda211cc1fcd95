"""The law that runs a policy file, on the lockstep graph: the same run as in-process, and a
bad file refused live with its reason, changing nothing."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from pendubot_controller.gains import thesis_gains
from pendubot_controller.policy_law import save_policy
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_msgs_py.names import CONTROLLER_NODE

from testkit.graph import GraphRun

pytestmark = pytest.mark.graph

START_GRAPH = Path(__file__).resolve().parents[1] / 'scripts' / 'start_graph.py'


def linear_policy(path: Path) -> str:
    gains = thesis_gains()
    w = np.array([[*(-np.asarray(gains.K, dtype=float)), 0.0]])
    save_policy(path, [(w, np.array([gains.u_e]))], squash=False, action_scale=1.0)
    return str(path)


def test_a_policy_file_balances_on_the_graph_as_in_process_and_a_bad_one_is_refused_live(
        tmp_path: Path) -> None:
    policy = linear_policy(tmp_path / 'linear.npz')
    opts = GraphOptions(clock='lockstep', mode='policy', disturbance=-1.6,
                        node_params={CONTROLLER_NODE: {'law.policy_file': policy}})
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(b'not a policy')
    with GraphRun(opts) as run:
        run.run_for(3.0, timeout=90)
        t, x = run.trajectory()
        refused = run.set_parameters(CONTROLLER_NODE, **{'law.policy_file': str(corrupt)})[0]
        assert not refused.successful and 'not a policy file' in refused.reason
        assert run.get_parameters(CONTROLLER_NODE, 'law.policy_file') == {
            'law.policy_file': policy}
    assert any(c['phase'] == 'balance' for c in run.controller)
    ref = simulate(LoopConfig(duration=3.0, supervisor=SupervisorSettings(
        integrator_mode='policy', disturbance_voltage=-1.6,
        law_params=(('policy_file', policy),))))
    n = len(ref.t)
    np.testing.assert_array_equal(t[:n], ref.t)
    np.testing.assert_array_equal(x[:n], ref.x)


def test_the_starter_refuses_a_policy_file_that_does_not_load_before_anything_starts(
        tmp_path: Path) -> None:
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(b'not a policy')
    for path, why in ((tmp_path / 'missing.npz', 'does not exist'),
                      (corrupt, 'not a policy file')):
        proc = subprocess.run(
            [sys.executable, str(START_GRAPH), '--clock', 'lockstep', '--duration', '1',
             '--law', 'policy', '--', '-p', f'pendubot_controller:law.policy_file:={path}'],
            capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert '--law policy' in proc.stderr and why in proc.stderr
        assert 'started' not in proc.stdout
