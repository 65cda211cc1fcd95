"""Live settings changes made off the sample path (live_change.py) and on the controller node.

A change that needs work (a law's new parameters, another law, a new target) is prepared on
a thread of its own while the loop goes on, and is in force from the first sample boundary
after it is ready; what needs no work, or comes while the loop is not running, is made at
once. The node's parameter callback then does no design at all.
"""

from __future__ import annotations

import math
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rclpy.parameter import Parameter

from pendubot_controller.controller_node import PendubotController
from pendubot_controller.live_change import LiveChanges
from pendubot_controller.supervisor import Supervisor, SupervisorSettings
from pendubot_model.model import upright_equilibrium
from pendubot_msgs_py.names import CONTROLLER_NODE, SIM_NODE
from pendubot_msgs_py.wire import encode_joint_states

from testkit.faults import FaultRun, assert_no_crash_in, realtime
from testkit.graph import wait_balanced
from testkit.inprocess import fresh, rclpy_context
from testkit.waiting import after, wait_until

GATED = f"{Path(__file__).resolve().parent / 'laws' / 'gated_law.py'}:GatedLaw"
DT = 0.002
TARGET_Q1 = math.radians(75.0)
NEAR_UPRIGHT = tuple(upright_equilibrium(TARGET_Q1).x + np.array([0.01, 0.0, -0.008, 0.0]))


@pytest.fixture()
def gate():
    """The GatedLaw's gate (closed: its new parameters wait), opened again afterwards."""
    from pendubot_controller.law_registry import load_object
    law = load_object(GATED)
    law.gate.clear()
    yield law.gate
    law.gate.set()


def balancing(mode: str = GATED, **settings: object) -> tuple[Supervisor, float]:
    sup = Supervisor(SupervisorSettings(integrator_mode=mode, **settings))
    for k in range(20):
        sup.update(k * DT, NEAR_UPRIGHT)
    assert sup.phase == 'balance'
    return sup, 20 * DT


def gain(sup: Supervisor) -> float:
    return sup.settings.law_values()['gain']


def test_a_change_that_needs_work_is_made_off_the_loop_and_in_force_at_a_sample_boundary(
        gate) -> None:
    sup, t = balancing()
    changes = LiveChanges(sup)
    law = sup.law
    changes.request(SupervisorSettings(integrator_mode=GATED, law_params=(('gain', 2.0),)))
    assert changes.pending
    for k in range(10):  # the loop goes on, with the law in force, while the work waits
        assert changes.at_sample() is None
        sup.update(t + k * DT, NEAR_UPRIGHT)
        assert sup.law is law and gain(sup) == 1.0
    gate.set()
    assert wait_until(lambda: changes.ready, 30), 'the prepared change'
    last = sup.last_u_law
    assert changes.at_sample() is None and not changes.pending
    assert gain(sup) == 2.0 and sup.law.gain == 2.0 and law.gain == 1.0
    assert sup.update(t + 10 * DT, NEAR_UPRIGHT).u_law != last  # the new gain acts
    assert changes.committed == 1
    changes.close()


def test_changes_asked_for_meanwhile_are_gathered_and_the_last_one_is_in_force(gate) -> None:
    sup, _ = balancing()
    changes = LiveChanges(sup)
    for value in (2.0, 2.5, 3.5):
        changes.request(SupervisorSettings(integrator_mode=GATED, law_params=(('gain', value),),
                                           disturbance_voltage=-value))
    assert gain(sup) == 1.0 and sup.settings.disturbance_voltage == 0.0
    gate.set()
    changes.finish()
    assert gain(sup) == 3.5 and sup.settings.disturbance_voltage == -3.5
    assert changes.committed == 2  # the first, then the newest of those asked for since
    changes.close()


def test_a_change_that_needs_no_work_or_comes_while_the_loop_stands_is_made_at_once(
        gate) -> None:
    sup, _ = balancing()
    changes = LiveChanges(sup)
    changes.request(SupervisorSettings(integrator_mode=GATED, disturbance_voltage=-1.6))
    assert sup.settings.disturbance_voltage == -1.6 and not changes.pending
    gate.set()
    changes.request(SupervisorSettings(integrator_mode=GATED, law_params=(('gain', 2.0),)),
                    running=False)
    assert gain(sup) == 2.0 and not changes.pending
    changes.close()


def test_a_change_whose_law_refuses_it_changes_nothing_and_says_why(gate) -> None:
    sup, _ = balancing()
    changes = LiveChanges(sup)
    before = (sup.settings, sup.law, sup.gains)
    gate.set()
    changes.request(SupervisorSettings(integrator_mode=GATED, law_params=(('gain', 3.0),)))
    assert wait_until(lambda: changes.ready, 30), 'the prepared change'
    reason = changes.at_sample()
    assert reason is not None and 'no design for a gain of 3' in reason
    assert (sup.settings, sup.law, sup.gains) == before
    assert changes.failed == 1 and changes.wanted is sup.settings and not changes.pending
    changes.close()


# ------------------------------------------------------------------------------- the node
@pytest.fixture(scope='module')
def context():
    with rclpy_context() as ctx:
        yield ctx


def estimates(node: PendubotController, first: int, count: int) -> None:
    for k in range(first, first + count):
        node._on_estimate(encode_joint_states(k * 2_000_000, NEAR_UPRIGHT))


@pytest.mark.graph
def test_the_node_answers_a_redesign_at_once_and_makes_it_at_a_later_sample(
        context, gate) -> None:
    with fresh(PendubotController, context, '/live', integrator_mode=GATED) as node:
        estimates(node, 0, 20)
        assert node.last_command.phase == 'balance' and node.loop_running()
        [result] = node.set_parameters([Parameter('law.gain', value=2.0)])
        assert result.successful  # answered with the gate closed: no design in the callback
        assert gain(node.supervisor) == 1.0
        estimates(node, 20, 5)
        gate.set()
        assert wait_until(lambda: node.changes.ready, 30), 'the prepared change'
        estimates(node, 25, 1)
        assert gain(node.supervisor) == 2.0
        node._publish_diagnostics()
        values = {kv.key: kv.value for kv in node.diagnostics.last.values}
        assert values['changes_made_off_the_loop'] == '1'


@pytest.mark.graph
def test_the_node_sets_back_a_change_its_law_refuses_and_reports_it(context, gate) -> None:
    with fresh(PendubotController, context, '/live_refused', integrator_mode=GATED) as node:
        estimates(node, 0, 20)
        gate.set()
        [result] = node.set_parameters([Parameter('law.gain', value=3.0)])
        assert result.successful  # only the design finds it wrong
        assert wait_until(lambda: node.changes.ready, 30), 'the prepared change'
        estimates(node, 20, 1)
        assert node.get_parameter('law.gain').value == 1.0, 'not set back'
        assert gain(node.supervisor) == 1.0
        node._publish_diagnostics()
        status = node.diagnostics.last
        assert status.level == DiagnosticStatus.WARN
        assert 'changes_not_made +1' in status.message


@pytest.mark.graph
def test_twenty_redesigns_in_real_time_trip_no_watchdog_and_drop_nothing(tmp_path: Path) -> None:
    # docs/usage.md's example: the LQR law's law.r, each value a new Riccati solve, while
    # the arm balances against the thesis's -1.6 V in real time (niceness -10, as the
    # other real-time fault tests: the loop's 2 ms are the machine's to keep).
    with FaultRun(realtime(mode='lqr_integral'), tmp_path / 'nodes.log',
                  record_loop=True) as run:
        wait_balanced(run, 0, 2.0, 120)
        sim = run.wait_diag(SIM_NODE, lambda d: 'watchdog_events' in d, 10, 'the sim')
        start_ns = run.states[-1][0]
        changes = []
        for i in range(20):
            r = 4.0 + 0.05 * i  # law.r: a new value, a new design, every time
            began = time.monotonic()
            [result] = run.set_parameters(CONTROLLER_NODE, **{'law.r': r})
            assert result.successful, result.reason
            changes.append(began)
            run.spin_until(after(0.25), 5, 'the next change')
        run.spin_until(after(2.5), 10, 'the diagnostics after the changes')
        end_ns = run.states[-1][0]
        assert run.get_parameters(CONTROLLER_NODE, 'law.r') == {'law.r': 4.95}
        controller = run.diag(CONTROLLER_NODE)
        after_changes = run.diag(SIM_NODE)
        log = run.log()
    during = {c['phase'] for c in run.controller if start_ns <= c['stamp_ns'] <= end_ns}
    assert during == {'balance'}, f'phases {during} during the changes'
    assert after_changes['watchdog_events'] == sim['watchdog_events'], 'the amplifier waited'
    assert controller['changes_not_made'] == 0 and controller['changes_made_off_the_loop'] >= 1
    assert controller['falls'] == 0 and not controller['estimates_stale']
    arrivals = np.array([t for t, _ in run.voltages])
    gaps = np.diff(arrivals)
    around = [gaps[(arrivals[1:] >= t) & (arrivals[1:] <= t + 0.25)].max() for t in changes]
    print(f'\nlongest gap between two motor_voltage commands within 0.25 s of a change: '
          f'median {1e3 * np.median(around):.1f} ms, most {1e3 * max(around):.1f} ms')
    assert_no_crash_in(log)
