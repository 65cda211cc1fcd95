"""Bad messages into the running graph: dropped, counted on /diagnostics, nothing poisoned.

While a lockstep graph swings up and balances, a test node publishes malformed, non-finite,
absurd and out-of-order messages on all three loop topics. Every one of them must be
counted by the node it reaches (``dropped_<topic>`` on /diagnostics), and the loop must go
on exactly as if they had never been sent: the trajectory equals the in-process loop.
"""

from __future__ import annotations

from pathlib import Path
import time

from builtin_interfaces.msg import Time
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_msgs_py.conversions import make_encoders, make_joint_states
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    OBSERVER_NODE,
    SIM_NODE,
)
from pendubot_msgs_py.qos import LOOP_QOS

from testkit.faults import (
    FaultRun,
    assert_diagnostics_follow,
    assert_follows,
    assert_no_crash_in,
    seconds_seen,
)
from testkit.waiting import wait_until

pytestmark = [pytest.mark.graph, pytest.mark.slow]

NAN, INF = float('nan'), float('inf')


def edited(msg: JointState, **fields: object) -> JointState:
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def bad_encoders() -> list[JointState]:
    """Each breaks one rule of the encoders message; stamp 0 is long past."""
    good = lambda: make_encoders(10**9, (-1.5, 0.1), 0.5)  # noqa: E731
    return [
        edited(good(), position=[0.1]),
        edited(good(), name=['shoulder', 'wrist']),
        edited(good(), position=[NAN, 0.0]),
        make_encoders(0, (-1.5, 0.1), 0.5),  # stamp going backwards
        edited(good(), effort=[INF, 0.0]),
        edited(good(), position=[1e9, 0.0]),  # finite but absurd
        edited(good(), header=edited(good().header, stamp=Time(sec=1, nanosec=2 * 10**9))),
        make_encoders(10**15, (-1.5, 0.1), 0.5),  # well formed, from far in the future
    ]


def bad_estimates() -> list[JointState]:
    good = lambda: make_joint_states(10**9, (1.3, 0.0, 0.26, 0.0))  # noqa: E731
    return [
        edited(good(), velocity=[0.0]),
        edited(good(), name=['elbow', 'shoulder']),
        edited(good(), velocity=[NAN, 0.0]),
        make_joint_states(0, (1.3, 0.0, 0.26, 0.0)),  # stamp going backwards
        edited(good(), velocity=[1e9, 0.0]),
        make_joint_states(10**15, (1.3, 0.0, 0.26, 0.0)),  # from far in the future
    ]


BAD_VOLTAGES = [NAN, INF, -INF, 5000.0]  # beyond max_command (1000 V)
ROUNDS = 12
# topic: (node that takes it, its drop counter on /diagnostics)
TARGETS = {ENCODERS_TOPIC: (OBSERVER_NODE, 'dropped_encoders'),
           JOINT_STATES_TOPIC: (CONTROLLER_NODE, 'dropped_joint_states'),
           MOTOR_VOLTAGE_TOPIC: (SIM_NODE, 'dropped_motor_voltage')}


def drops(run: FaultRun, topic: str) -> int:
    node, key = TARGETS[topic]
    return int(run.diag(node).get(key, 0))


class Vandal:
    """Publishes bad messages on the loop topics, one per topic at a time, in turn.

    Paced (one per topic per call, a call every 5 ms or so): a flood faster than a node
    takes its messages would overflow the keep-last(10) loop queues, and the next message
    lost could be a good one (then the lockstep sim waits lockstep_timeout and goes on with 0 V).
    """

    def __init__(self, node: Node) -> None:
        self.pubs = {t: node.create_publisher(kind, t, LOOP_QOS) for t, kind in (
            (ENCODERS_TOPIC, JointState), (JOINT_STATES_TOPIC, JointState),
            (MOTOR_VOLTAGE_TOPIC, Float64))}
        self.todo = {ENCODERS_TOPIC: bad_encoders() * ROUNDS,
                     JOINT_STATES_TOPIC: bad_estimates() * ROUNDS,
                     MOTOR_VOLTAGE_TOPIC: [Float64(data=v) for v in BAD_VOLTAGES] * ROUNDS}
        self.sent = dict.fromkeys(self.pubs, 0)

    def ready(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def make_contact(self, run: FaultRun, timeout: float = 60) -> dict[str, int]:
        """Make sure every target node takes this vandal's messages; its drop counts then.

        A publisher sees a subscription matched before that subscription has matched the
        publisher (discovery goes both ways), and what is sent in between can be lost. So one
        always-bad message per topic is sent, again every 0.5 s, until its node has counted a
        drop; then the counts are read once they have stopped moving: the baseline that each
        message sent from now on must add exactly one to.
        """
        contact = {ENCODERS_TOPIC: bad_encoders()[0],
                   JOINT_STATES_TOPIC: bad_estimates()[0],
                   MOTOR_VOLTAGE_TOPIC: Float64(data=NAN)}
        waiting = set(TARGETS)

        def send_again() -> None:
            for topic in waiting:
                self.pubs[topic].publish(contact[topic])
            run.spin_for(0.5)
            waiting.difference_update({t for t in waiting if drops(run, t) > 0})

        assert wait_until(lambda: not waiting, timeout, send_again), \
            f'no drop counted from the vandal on {waiting}'
        while True:
            before = {t: drops(run, t) for t in TARGETS}
            t0 = run.sim_time()
            run.spin_until(lambda t0=t0: run.sim_time() > t0 + 2.5, 60, 'two diagnostics periods')
            after = {t: drops(run, t) for t in TARGETS}
            if after == before:
                return after

    def done(self) -> bool:
        return not any(self.todo.values())

    def publish_next(self) -> None:
        for topic, todo in self.todo.items():
            if todo:
                self.pubs[topic].publish(todo.pop(0))
                self.sent[topic] += 1


def test_bad_messages_are_dropped_counted_and_change_nothing_in_lockstep(
        tmp_path: Path) -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6)
    with FaultRun(opts, tmp_path / 'nodes.log', record_controller=False) as run:
        vandal = Vandal(run.node)
        run.spin_until(lambda: vandal.ready() and len(run.states) > 20, 60,
                       'the loop running and the vandal matched')
        baseline = vandal.make_contact(run)
        began = run.sim_time()
        next_at = 0.0
        while not vandal.done():
            if time.monotonic() >= next_at:
                vandal.publish_next()
                next_at = time.monotonic() + 0.005
            run.spin_a_little(0.005)
        ended = run.sim_time()
        for topic, (node, key) in TARGETS.items():
            n = baseline[topic] + vandal.sent[topic]
            run.wait_diag(node, lambda d, key=key, n=n: d.get(key) == n, 60,
                          f'{node} to report {n} {key}')
        seconds = ended + 1.0
        run.run_for(seconds, timeout=90)
        run.wait_diag(CONTROLLER_NODE, lambda d: d.get('samples', 0) > seconds * 500, 30,
                      'the controller diagnostics')
        assert run.status(CONTROLLER_NODE).message == 'balance'
        log = run.log()
    ref = simulate(LoopConfig(duration=seconds_seen(run), supervisor=SupervisorSettings(
        integrator_mode='conditional', disturbance_voltage=-1.6)))
    compared = assert_follows(run, ref, 'with bad messages', min_share=0.1)
    assert assert_diagnostics_follow(run, ref, 'with bad messages') >= 1
    # Throttled: far fewer warnings than dropped messages.
    warnings = log.count('dropped a message on')
    total = sum(vandal.sent.values())
    assert 3 <= warnings < total / 4, f'{warnings} warnings for {total} drops'
    assert began < ended, 'the bad messages were not sent while the loop ran'
    print(f'\nbad messages: {total} sent between t = {began:.2f} and {ended:.2f} s, all counted, '
          f'{warnings} (throttled) warnings, trajectory unchanged ({compared} samples)')
    assert_no_crash_in(log)
