"""Parameters under faults: refusals change nothing; a burst of changes drops nothing.

Extends tests/test_graph_parameters.py (which covers the basic refusals and atomic batches)
with every kind of refusal on every node while a lockstep loop runs, checked against the
in-process loop, and with 1,000 changes in a burst while a real-time arm balances.
"""

from __future__ import annotations

import math
from pathlib import Path
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

from testkit.faults import (
    FaultRun,
    assert_diagnostics_follow,
    assert_follows,
    assert_no_crash_in,
    realtime,
    seconds_seen,
)
from testkit.graph import balanced_for, upright_error, wait_balanced

pytestmark = [pytest.mark.graph, pytest.mark.slow]

#: (node, parameter, refused value, words of the reason) beyond test_graph_parameters.
REFUSED = [
    # wrong type (ROS's own check, before the node's)
    (CONTROLLER_NODE, 'mu', 1, 'type'),
    (CONTROLLER_NODE, 'disturbance_in_swing_up', 1.0, 'type'),
    (SIM_NODE, 'encoder_counts_per_rev', 1250.5, 'type'),
    (SIM_NODE, 'rate_hz', 'fast', 'type'),
    (OBSERVER_NODE, 'epsilon', [0.008], 'type'),
    # out of range
    (SIM_NODE, 'rate_hz', 10.0, 'range'),
    (SIM_NODE, 'encoder_counts_per_rev', 2, 'range'),
    (SIM_NODE, 'command_timeout', 0.0, 'range'),
    (SIM_NODE, 'max_command', math.inf, 'range'),
    (OBSERVER_NODE, 'max_gap', -1.0, 'range'),
    (CONTROLLER_NODE, 'target_q1', 4.0, 'range'),
    (CONTROLLER_NODE, 'estimate_timeout', 0.0, 'range'),
    (CONTROLLER_NODE, 'catch_window', math.nan, ''),
    # unknown choice, or a balance law that is not registered
    (CONTROLLER_NODE, 'integrator_mode', 'PID', 'unknown name'),
    (CONTROLLER_NODE, 'integrator_mode', '', 'non-empty'),
    (CONTROLLER_NODE, 'gain_source', 'Thesis', 'not one of'),
    # read-only, or fixed at start-up
    (SIM_NODE, 'initial_q1', 0.0, 'read-only'),
    (SIM_NODE, 'wait_for_true_state_subscribers', 0, 'read-only'),
    (OBSERVER_NODE, 'use_sim_time', False, 'start-up'),
    (CONTROLLER_NODE, 'use_sim_time', False, 'start-up'),
    # valid alone, not together with the rest: the thesis gains are for 75 deg only
    (CONTROLLER_NODE, 'target_q1', 1.0, 'thesis'),
    # no such parameter
    (CONTROLLER_NODE, 'kp', 1.0, 'undeclared'),
]


def test_every_refusal_says_why_and_leaves_the_loop_exactly_as_it_was(
        tmp_path: Path) -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6)
    with FaultRun(opts, tmp_path / 'nodes.log', record_controller=False) as run:
        run.run_for(0.5, timeout=60)
        names = {(node, name) for node, name, _, _ in REFUSED if name != 'kp'}
        before = {key: run.get_parameters(*key) for key in names}
        for node, name, value, words in REFUSED:
            result = run.set_parameters(node, **{name: value})[0]
            assert not result.successful, f'{node} accepted {name} = {value!r}'
            assert words.lower() in result.reason.lower(), (name, value, result.reason)
        after = {key: run.get_parameters(*key) for key in names}
        refused_until = run.sim_time()
        seconds = refused_until + 1.0
        run.run_for(seconds, timeout=90)
        log = run.log()
    assert after == before
    ref = simulate(LoopConfig(duration=seconds_seen(run), supervisor=SupervisorSettings(
        integrator_mode='conditional', disturbance_voltage=-1.6)))
    assert_follows(run, ref, 'with refused values', min_share=0.1)
    assert assert_diagnostics_follow(run, ref, 'with refused values') >= 1
    print(f'\nrefusals: {len(REFUSED)} refused between t = 0.5 and {refused_until:.2f} s of '
          'the loop, trajectory unchanged')
    assert_no_crash_in(log)


#: The burst's changes, in turn (sane values, as a user would try them while balancing).
BURST = [('mu', 0.2), ('integrator_mode', 'none'), ('disturbance_voltage', -1.5),
         ('mu', 0.25), ('integrator_mode', 'integral'), ('disturbance_voltage', -1.6),
         ('integrator_mode', 'conditional')]


def test_a_burst_of_1000_changes_while_balancing_crashes_nothing_and_keeps_the_arm_up(
        tmp_path: Path) -> None:
    # At a raised priority, like a lab PC's control loop: what is tested is the parameter
    # handling, not whether other jobs on this machine leave the rig its 2 ms.
    with FaultRun(realtime(nice=-10), tmp_path / 'nodes.log') as run:
        wait_balanced(run, 0, 2.0, 120)
        client = AsyncParameterClient(run.node, CONTROLLER_NODE)
        run.spin_until(client.services_are_ready, 30, 'the parameter services')
        falls = run.diag(CONTROLLER_NODE).get('falls', 0)
        start_ns = run.states[-1][0]
        pending, answered, refused, sent = [], 0, [], 0
        began = time.monotonic()
        while answered < 1000:
            while sent < 1000 and len(pending) < 8:
                name, value = BURST[sent % len(BURST)]
                pending.append(client.set_parameters([Parameter(name, value=value)]))
                sent += 1
            run.spin_until(lambda: any(f.done() for f in pending), 30, 'an answer')
            for f in [f for f in pending if f.done()]:
                pending.remove(f)
                answered += 1
                refused += [r.reason for r in f.result().results if not r.successful]
        burst_s = time.monotonic() - began
        end_ns = run.states[-1][0]
        assert not refused, refused[:5]
        during = [c['phase'] for c in run.controller if start_ns <= c['stamp_ns'] <= end_ns]
        assert during and set(during) == {'balance'}, f'phases {set(during)} in the burst'
        # Answered in order: the last of each kind were changes 998 (integral), 997 (mu
        # 0.25) and 999 (-1.6 V).
        final = run.get_parameters(CONTROLLER_NODE, 'integrator_mode', 'mu',
                                   'disturbance_voltage')
        assert final == {'integrator_mode': 'integral', 'mu': 0.25,
                         'disturbance_voltage': -1.6}
        run.spin_until(lambda: balanced_for(run, start_ns) >= (end_ns - start_ns) * 1e-9 + 2,
                       60, '2 s of balance after the burst')
        assert run.diag(CONTROLLER_NODE).get('falls', 0) == falls
        assert upright_error(run.states[-1][1]) < 0.2
        log = run.log()
    print(f'\nburst: 1000 changes in {burst_s:.1f} s (8 in flight), arm balanced throughout')
    assert_no_crash_in(log)
