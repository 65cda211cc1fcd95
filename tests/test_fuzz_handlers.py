"""Fuzzing the nodes' message handlers in-process: nothing escapes, bad input changes nothing.

Each node is constructed in this process on an rclpy Context of its own (nothing spins);
the hypothesis-generated messages go straight to its ``_on_*`` handler, serialized as a raw
subscription delivers them. For every message
an oracle written from the interface (docs/design.md) says whether it must be accepted;
a refused one must be counted (``RejectCounter``) and leave the node's state exactly as it
was, an accepted one must move the node on.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.context import Context
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_controller.controller_node import PendubotController
from pendubot_msgs_py.names import (
    ENCODERS_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
)
from pendubot_msgs_py.wire import encode_encoders
from pendubot_observer.observer_node import PendubotObserver
from pendubot_sim.sim_node import PendubotSim

from testkit.inprocess import fresh, rclpy_context
from testkit.strategies import (
    DT_NS,
    NS,
    any_float,
    joint_states,
    sane_float,
    set_stamp,
    stamp_ns_of,
)

pytestmark = pytest.mark.graph

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def within(values: object, bound: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= bound for v in values)


def interface_ok(msg: JointState, encoders: bool) -> bool:
    """Whether the message follows the interface and is plausible, stamp order aside.

    Plausible: angles within 1e6 rad, rates within 1e6 rad/s, the applied voltage within
    1e3 V (node_tools.MAX_*), so that the arithmetic downstream stays finite.
    """
    if list(msg.name) != list(JOINT_NAMES) or stamp_ns_of(msg) is None:
        return False
    if len(msg.position) != 2 or not within(msg.position, 1e6):
        return False
    if encoders:
        return (len(msg.effort) == 2 and within(msg.effort[:1], 1e3)
                and len(msg.velocity) in (0, 2))
    return len(msg.velocity) == 2 and within(msg.velocity, 1e6) and len(msg.effort) in (0, 2)


# ------------------------------------------------------------------------------ nodes
@pytest.fixture(scope='module')
def context() -> Iterator[Context]:
    with rclpy_context() as ctx:
        yield ctx


def observer_state(node: PendubotObserver) -> tuple:
    o = node.observer
    return (o.estimate, o._last_y, o._last_t, node.stamps.last_ns, node.samples)


def controller_state(node: PendubotController) -> tuple:
    s = node.supervisor
    law = s.law
    return (s.phase, s.last_u_law, s.watch.settle_started, s.watch.misses, s._last_t,
            s.catches, s.falls,
            type(law), law.state(), node.stamps.last_ns, node.samples,
            node.last_command, node._last_receive_ns)


def sim_state(node: PendubotSim) -> tuple:
    return (node.plant.x, node.k, node.t_ns, node.applied, node.command,
            node._commands_since_tick, node._last_command_stamp, node._sent_time)


# ------------------------------------------------------------------------------ tests
def feed_joint_states(node, handler, topic: str, messages: list, encoders: bool,
                      state) -> None:
    """Feed messages to a JointState handler, checking each against the oracle."""
    last_ns = node.stamps.last_ns
    for kind, msg in messages:
        set_stamp(msg, kind, last_ns)
        stamp = stamp_ns_of(msg)
        in_order = (interface_ok(msg, encoders) and (last_ns is None or stamp > last_ns)
                    and stamp <= time.time_ns() + 10**9)  # not from the future
        before, samples = state(node), node.samples
        dropped = node.rejects.counts[topic]
        handler(serialize_message(msg))
        dropped_now = node.rejects.counts[topic] - dropped
        if in_order:
            assert dropped_now == 0, f'a valid message was dropped: {msg}'
            assert node.samples == samples + 1
            assert node.stamps.last_ns == stamp
            last_ns = stamp
        else:
            # Ten backwards stamps in a row may restart the clock (test_stamp_guard);
            # these runs are too short and too mixed for that.
            assert dropped_now == 1, f'a bad message was not counted: {msg}'
            assert state(node) == before, f'a dropped message changed the state: {msg}'


@FUZZ
@given(st.lists(joint_states(encoders=True), min_size=1, max_size=25))
def test_observer_drops_bad_encoders_and_keeps_its_estimate(context: Context,
                                                            messages: list) -> None:
    with fresh(PendubotObserver, context, 'fuzz_handlers') as node:
        feed_joint_states(node, node._on_encoders, ENCODERS_TOPIC, messages, True,
                          observer_state)
        est = node.observer.estimate
        assert est is None or np.all(np.isfinite(est)), 'the estimate ran away'
        assert est is None or max(map(abs, est)) <= 1e6


@FUZZ
@given(st.lists(joint_states(encoders=False), min_size=1, max_size=25))
def test_controller_drops_bad_estimates_and_keeps_its_state(context: Context,
                                                            messages: list) -> None:
    with fresh(PendubotController, context, 'fuzz_handlers', disturbance_voltage=-1.6) as node:
        feed_joint_states(node, node._on_estimate, JOINT_STATES_TOPIC, messages, False,
                          controller_state)
        assert node.last_command is None or math.isfinite(node.last_command.voltage)


@FUZZ
@given(st.sampled_from(['realtime', 'lockstep']),
       st.lists(st.one_of(sane_float, any_float, st.floats(-2e3, 2e3)), min_size=1,
                max_size=40))
def test_sim_drops_bad_commands_and_keeps_its_state(context: Context, clock_mode: str,
                                                     commands: list[float]) -> None:
    with fresh(PendubotSim, context, 'fuzz_handlers', clock_mode=clock_mode) as sim:
        sim.started = sim.lockstep  # as if the loop had closed: every command steps the arm
        limit = sim.ros_params['max_command']
        for value in commands:
            before = sim_state(sim)
            dropped = sim.rejects.counts[MOTOR_VOLTAGE_TOPIC]
            sim._on_voltage(serialize_message(Float64(data=value)))
            dropped_now = sim.rejects.counts[MOTOR_VOLTAGE_TOPIC] - dropped
            if math.isfinite(value) and abs(value) <= limit:
                assert dropped_now == 0
                if sim.lockstep:
                    assert sim.k == before[1] + 1
                    assert sim.applied == max(-10.0, min(10.0, value))
                else:
                    assert sim.command == value
            else:
                assert dropped_now == 1, f'{value!r} V was not refused'
                assert sim_state(sim) == before, f'a refused {value!r} V changed the sim'


def test_a_jump_in_the_readings_restarts_the_observer_instead_of_running_away(
        context: Context) -> None:
    """Finding of the fuzzing above: an encoder reading of 1e153 rad (finite, so valid by
    the message checks) made the estimate overflow to inf, and every later sample was
    then refused: the observer was dead for good. Now readings beyond 1e6 rad are dropped,
    and an estimate that still runs away restarts the observer at the measurement."""
    with fresh(PendubotObserver, context, 'fuzz_handlers') as node:
        node._on_encoders(encode_encoders(DT_NS, (0.0, 0.0), 0.0))
        node._on_encoders(encode_encoders(2 * DT_NS, (1e153, 0.0), 0.0))
        assert node.rejects.counts[ENCODERS_TOPIC] == 1
        node._on_encoders(encode_encoders(3 * DT_NS, (5e5, 0.0), 0.0))  # plausible, a jump
        assert node.restarts == 1
        assert node.observer.estimate == (5e5, 0.0, 0.0, 0.0)
        for k in range(4, 10):
            node._on_encoders(encode_encoders(k * DT_NS, (0.01 * k, 0.0), 0.5))
        assert node.samples == 8 and node.restarts == 2
        assert max(map(abs, node.observer.estimate)) < 10.0


@FUZZ
@given(st.lists(st.binary(max_size=120), min_size=1, max_size=10))
def test_bytes_that_are_no_message_are_dropped_and_change_nothing(context: Context,
                                                                  blobs: list[bytes]) -> None:
    """What a raw subscription may deliver from a sender of another type or layout."""
    with fresh(PendubotObserver, context, 'fuzz_handlers') as obs, \
            fresh(PendubotController, context, 'fuzz_handlers') as ctl, \
            fresh(PendubotSim, context, 'fuzz_handlers', clock_mode='lockstep') as sim:
        sim.started = True
        obs._on_encoders(encode_encoders(5 * NS, (-math.pi / 2, 0.0), 0.0))
        for blob in blobs:
            for node, handler, topic, state in (
                    (obs, obs._on_encoders, ENCODERS_TOPIC, observer_state),
                    (ctl, ctl._on_estimate, JOINT_STATES_TOPIC, controller_state),
                    (sim, sim._on_voltage, MOTOR_VOLTAGE_TOPIC, sim_state)):
                before, dropped = state(node), node.rejects.counts[topic]
                handler(blob)
                if node.rejects.counts[topic] == dropped:  # taken: it was a valid message
                    assert state(node) != before
                else:
                    assert state(node) == before, f'refused bytes changed {topic}: {blob!r}'
