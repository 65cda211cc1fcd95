"""A user's balance law in the controller node and on the lockstep graph: chosen by spec,
its parameters as law.<name> ROS parameters, its states in controller_state, its faults in
/diagnostics (docs/controllers.md)."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest

from pendubot_controller.controller_node import PendubotController
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_msgs_py.names import CONTROLLER_NODE
from pendubot_msgs_py.wire import encode_joint_states

from testkit.graph import GraphRun
from testkit.inprocess import fresh, rclpy_context

pytestmark = pytest.mark.graph

LAWS = Path(__file__).resolve().parent / 'laws' / 'user_laws.py'
ETA, FAILING = f'{LAWS}:EtaLaw', f'{LAWS}:FailingLaw'
HANGING = (-math.pi / 2, 0.0, 0.0, 0.0)


@pytest.fixture(scope='module')
def context():
    with rclpy_context() as ctx:
        yield ctx


def test_a_users_law_on_the_graph_equals_the_in_process_loop_and_reports_its_state() -> None:
    opts = GraphOptions(clock='lockstep', mode=ETA, disturbance=-1.6,
                        node_params={CONTROLLER_NODE: {'law.scale': 1.5}})
    with GraphRun(opts) as run:
        run.run_for(4.0, timeout=90)
        t, x = run.trajectory()
        states = [c['states'] for c in run.controller if c['phase'] == 'balance']
        assert run.get_parameters(CONTROLLER_NODE, 'law.scale') == {'law.scale': 1.5}
        refused = run.set_parameters(CONTROLLER_NODE, **{'law.scale': 9.0})[0]
        assert not refused.successful and 'range' in refused.reason
        unknown = run.set_parameters(CONTROLLER_NODE, integrator_mode=f'{LAWS}:NoSuchLaw')[0]
        assert not unknown.successful and 'NoSuchLaw' in unknown.reason
        # a law chosen live gets its parameters declared then
        switched = run.set_parameters(CONTROLLER_NODE, integrator_mode=FAILING)[0]
        assert switched.successful, switched.reason
        assert run.get_parameters(CONTROLLER_NODE, 'law.fail_at', 'law.how') == {
            'law.fail_at': 100, 'law.how': 'raise'}
    ref = simulate(LoopConfig(duration=4.0, supervisor=SupervisorSettings(
        integrator_mode=ETA, disturbance_voltage=-1.6, law_params=(('scale', 1.5),))))
    n = len(ref.t)
    np.testing.assert_array_equal(t[:n], ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9
    assert states and all(set(s) == {'sigma', 'zeta', 'eta'} for s in states)
    eta = ref.law_state['eta'][ref.phase == 1]
    np.testing.assert_array_equal([s['eta'] for s in states][:len(eta)], eta[:len(states)])


def test_a_failing_law_is_counted_at_error_level_and_never_crashes_the_node(context) -> None:
    with fresh(PendubotController, context, '/law_fault', integrator_mode=FAILING,
               **{'law.fail_at': 3, 'law.how': 'nan'}) as node:
        sup = node.supervisor
        # hang still, then arrive upright in the catch window and stay there
        node._on_estimate(encode_joint_states(0, HANGING))
        upright = (math.radians(75.0), 0.0, math.radians(15.0), 0.0)
        for k in range(1, 4):  # caught at sample 1: the law's third call gives nan
            node._on_estimate(encode_joint_states(k * 2_000_000, upright))
        assert sup.law_faults == 1 and node.last_command.voltage == 0.0
        assert sup.phase == 'settle'
        for k in range(4, 8):  # and the node goes on
            node._on_estimate(encode_joint_states(k * 2_000_000, upright))
        assert node.samples == 8
        node._publish_diagnostics()
        status = node.diagnostics.last
        assert status.level == DiagnosticStatus.ERROR and 'law_faults +1' in status.message
        assert any(kv.key == 'last_law_fault' and 'not a finite voltage' in kv.value
                   for kv in status.values)
        node._publish_diagnostics()
        assert node.diagnostics.last.level == DiagnosticStatus.OK  # nothing new since


@pytest.mark.parametrize('override, reason', [
    ('integrator_mode:=pid', "unknown name 'pid'"),
    (f'integrator_mode:={LAWS}:BrokenLaw', 'does not construct: RuntimeError: no gains'),
    ('law.gamma:=0.0', 'law.gamma'),
])
def test_a_node_started_with_a_law_it_cannot_run_says_why_and_exits_2(override, reason):
    proc = subprocess.run([sys.executable, '-m', 'pendubot_controller.controller_node',
                           '--ros-args', '-p', override], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'refused its start-up parameters' in lines[0], proc.stderr
    assert reason in lines[0]
