"""/diagnostics that say what is wrong: levels from the counters, names, hardware ids.

The lab's nodes are built in the test process (unspun) and driven through their handlers;
each `_publish_diagnostics` call closes one diagnostics period.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus
import pytest

from pendubot_controller.controller_node import PendubotController
from pendubot_msgs_py.diagnostics import assess, rig_hardware_id, status_node
from pendubot_msgs_py.wire import encode_joint_states, encode_voltage
from pendubot_observer.observer_node import PendubotObserver
from pendubot_sim.sim_node import PendubotSim

from testkit.inprocess import fresh, rclpy_context

pytestmark = pytest.mark.graph

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
UPRIGHT = (math.radians(75.0), 0.0, math.radians(15.0), 0.0)


@pytest.fixture(scope='module')
def context():
    with rclpy_context() as ctx:
        yield ctx


def report(node) -> DiagnosticStatus:
    node._publish_diagnostics()
    return node.diagnostics.last


def test_levels_from_counters() -> None:
    assert assess({}, {'late_samples': 0, 'step': 5}) == (OK, [])
    assert assess({'late_samples': 2}, {'late_samples': 5}) == (WARN, ['late_samples +3'])
    assert assess({'late_samples': 5}, {'late_samples': 5}) == (OK, [])
    assert assess({}, {'dropped_encoders': 1}) == (WARN, ['dropped_encoders +1'])
    assert assess({'falls': 0, 'watchdog_events': 0}, {'falls': 1, 'watchdog_events': 1}) == (
        ERROR, ['falls +1', 'watchdog_events +1'])
    assert assess({}, {'samples': 10}, {'estimates stale': True}) == (ERROR, ['estimates stale'])
    assert assess({}, {'estimates_stale': True}) == (OK, [])  # a flag, not a counter
    assert assess({'restarts': 1}, {'restarts': 2})[0] == WARN


def test_names_and_hardware_ids_name_node_task_and_rig(context) -> None:
    for kind, name in ((PendubotSim, 'pendubot_sim: loop'),
                       (PendubotObserver, 'pendubot_observer: estimate'),
                       (PendubotController, 'pendubot_controller: supervisor')):
        with fresh(kind, context, '/rig7') as node:
            status = report(node)
            assert status.name == name
            assert status.hardware_id == 'pendubot:/rig7' == rig_hardware_id('rig7')
            assert status_node(status, 'rig7') == node.get_name()
            assert status_node(status, '') is None, 'a status of another rig'
        with fresh(kind, context, '/') as node:
            assert report(node).hardware_id == 'pendubot:/'


def test_sim_warns_for_the_period_in_which_samples_came_late(context) -> None:
    with fresh(PendubotSim, context, '/diag_sim') as sim:
        sim._tick()                         # sample 0
        sim._on_voltage(encode_voltage(0.5))
        sim._tick()                         # answered
        assert report(sim).level == OK
        sim._tick()                         # no command since the last sample: late
        sim._tick()
        status = report(sim)
        assert status.level == WARN
        assert status.message == 'running: late_samples +2'
        assert report(sim).level == OK, 'nothing rose in this period'


def test_observer_warns_for_dropped_messages_then_recovers(context) -> None:
    with fresh(PendubotObserver, context, '/diag_obs') as obs:
        assert report(obs).level == OK
        obs._on_encoders(b'\x00\x01\x00\x00 not a message')
        status = report(obs)
        assert status.level == WARN and 'dropped_encoders +1' in status.message
        assert report(obs).level == OK


def test_controller_errors_on_a_fall_and_on_stale_estimates(context) -> None:
    with fresh(PendubotController, context, '/diag_ctl') as ctl:
        dt = 2_000_000
        for k in range(5):
            ctl._on_estimate(encode_joint_states(k * dt, UPRIGHT))
        assert ctl.last_command.phase == 'balance'
        assert report(ctl).level == OK
        fallen = (UPRIGHT[0], 0.0, UPRIGHT[2] + 1.5, 0.0)
        ctl._on_estimate(encode_joint_states(5 * dt, fallen))
        status = report(ctl)
        assert status.level == ERROR and 'falls +1' in status.message
        assert report(ctl).level == OK
        ctl.stale = True
        status = report(ctl)
        assert status.level == ERROR and 'estimates stale' in status.message
