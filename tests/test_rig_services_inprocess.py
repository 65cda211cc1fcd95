"""The services' handlers of the lab's nodes, built in the test process and called
directly: a node that is stopping (spin_node's stop event set) refuses with the reason,
and changes nothing; one that runs does what was asked."""

from __future__ import annotations

import threading

import pytest
from std_srvs.srv import SetBool, Trigger

from pendubot_controller.controller_node import PendubotController
from pendubot_sim.sim_node import PendubotSim

from testkit.inprocess import fresh, rclpy_context

pytestmark = pytest.mark.graph


def test_a_stopping_node_refuses_a_reset_or_an_enable_and_says_why() -> None:
    with rclpy_context() as ctx, fresh(PendubotSim, ctx, 'svc') as sim, \
            fresh(PendubotController, ctx, 'svc') as controller:
        answer = sim._on_reset(Trigger.Request(), Trigger.Response())
        assert answer.success and sim.resets.pending
        answer = controller._on_enable(SetBool.Request(data=False), SetBool.Response())
        assert answer.success and not controller.gate.enabled
        for node in (sim, controller):
            node.stopping.event = threading.Event()
            node.stopping.event.set()
        sim.resets.take()
        answer = sim._on_reset(Trigger.Request(), Trigger.Response())
        assert not answer.success and 'stopping' in answer.message
        assert not sim.resets.pending
        answer = controller._on_enable(SetBool.Request(data=True), SetBool.Response())
        assert not answer.success and 'stopping' in answer.message
        assert not controller.gate.enabled
