"""The amplifier watchdog of the real graph: 0 V when commands stop, never a frozen loop.

Realtime: a controller that stops answering (SIGSTOP) leaves the amplifier at 0 V after
``command_timeout``, said once; once it runs again (SIGCONT) its commands drive the arm
again and the supervisor brings it back to balance. Lockstep: a test client in place of
the controller answers only some steps; each missing answer is waited for
``lockstep_timeout`` (wall clock), then 0 V is applied and the loop goes on.
"""

from __future__ import annotations

import math
from pathlib import Path
import signal
import time

import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_lab.rig.launcher import GraphOptions
from pendubot_model.model import HANGING, NOMINAL
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    ENCODERS_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    SIM_NODE,
)
from pendubot_msgs_py.node_tools import WALL_CLOCK, HeldPublisher
from pendubot_msgs_py.qos import LOOP_QOS
from pendubot_msgs_py.stamps import stamp_to_ns
from pendubot_sim.plant import Plant

from testkit.faults import (
    FaultRun,
    assert_no_crash_in,
    first_balance_after,
    phases_after,
    phases_start,
    realtime,
)
from testkit.graph import upright_error, wait_balanced

pytestmark = [pytest.mark.graph, pytest.mark.slow]

DT_NS = 2_000_000


def test_realtime_amplifier_goes_to_0_v_when_commands_stop_and_resumes(tmp_path: Path) -> None:
    with FaultRun(realtime(), tmp_path / 'nodes.log', record_loop=True) as run:
        wait_balanced(run, 0, 2.0, 120)
        run.spin_until(lambda: run.diag(SIM_NODE).get('step', 0) > 0, 60, 'sim diagnostics')
        events = run.diag(SIM_NODE)['watchdog_events']
        n0 = len(run.encoders)

        log_at = len(run.log())
        run.kill(CONTROLLER_NODE, signal.SIGSTOP)
        try:
            stopped_at = time.monotonic()
            run.spin_until(lambda: run.diag(SIM_NODE)['watchdog_events'] > events, 60,
                           'the watchdog event in the diagnostics')
            tripped = run.diag(SIM_NODE)['watchdog_events']
            run.spin_for(1.5)  # stays off, and says so only once
            assert run.diag(SIM_NODE)['watchdog_events'] == tripped
            stopped = run.encoders[n0:]
            first_zero = next(i for i, (_, v) in enumerate(stopped) if v == 0.0)
            assert all(v == 0.0 for _, v in stopped[first_zero:]), 'voltage came back'
            assert len(stopped) - first_zero > 250, 'too few 0 V samples seen'
            # The last command is held for command_timeout, then 0 V.
            held = first_zero - 1
            while held > 0 and stopped[held - 1][1] == stopped[first_zero - 1][1]:
                held -= 1
            hold_s = (stopped[first_zero][0] - stopped[held][0]) * 1e-9
            assert 0.04 <= hold_s <= 0.5, f'last command held {hold_s:.3f} s'
            warnings = run.log()[log_at:].count('no motor_voltage for 0.05 s')
            assert warnings == 1, f'{warnings} watchdog warnings'
            assert run.voltages[-1][0] < stopped_at + 1.0, 'commands while stopped'
        finally:
            run.kill(CONTROLLER_NODE, signal.SIGCONT)
        resumed_ns = run.states[-1][0]
        run.spin_until(lambda: len(run.voltages) > 0 and run.voltages[-1][0] > stopped_at + 1,
                       60, 'commands again')
        run.spin_until(lambda: any(v != 0.0 for _, v in run.encoders[-50:]), 60,
                       'a voltage applied again')
        run.spin_until(lambda: 'resumed' in run.log()[log_at:], 60,
                       'the sim saying commands resumed')
        # The arm fell while the amplifier was off: settle, swing up, balance again.
        wait_balanced(run, resumed_ns, 2.0, 120)
        assert upright_error(run.states[-1][1]) < 0.2
        phases = phases_after(run, resumed_ns)
        assert phases[phases.index('settle') + 1] == 'swing_up', phases
        back = first_balance_after(run, phases_start(run, resumed_ns, 'swing_up'))
        print(f'\nwatchdog: last command held {hold_s * 1e3:.1f} ms, then 0 V; '
              f'balance again {(back - resumed_ns) * 1e-9:.1f} s after the controller '
              f'resumed (phases {phases})')
        assert_no_crash_in(run.log())


class PartialAnswerer:
    """Answers the lockstep sim's encoders samples, except every `skip_every`-th step."""

    def __init__(self, node: Node, skip_every: int = 5) -> None:
        self.skip_every = skip_every
        self.received: list[tuple[int, float, float]] = []  # (k, effort, wall time)
        self.answered: dict[int, float] = {}
        self.pub = HeldPublisher(node.create_publisher(Float64, MOTOR_VOLTAGE_TOPIC, LOOP_QOS),
                                 hold=True)
        node.create_subscription(JointState, ENCODERS_TOPIC, self._on_encoders, LOOP_QOS)
        node.create_timer(0.01, self.pub.flush, clock=WALL_CLOCK)

    @staticmethod
    def command(k: int) -> float:
        return 3.0 * math.sin(k / 7.0) + 0.5

    def skips(self, k: int) -> bool:
        return k % self.skip_every == 2

    def _on_encoders(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        k = stamp_to_ns(stamp) // DT_NS
        self.received.append((k, msg.effort[0], time.monotonic()))
        if not self.skips(k):
            self.answered[k] = self.command(k)
            self.pub.publish(Float64(data=self.command(k)))


def test_lockstep_missing_answers_are_waited_for_then_0_v_and_the_loop_goes_on(
        tmp_path: Path) -> None:
    timeout = 0.3
    opts = GraphOptions(clock='lockstep',
                        node_params={SIM_NODE: {'lockstep_timeout': timeout}})
    clients: list[PartialAnswerer] = []
    with FaultRun(opts, tmp_path / 'nodes.log', order=(SIM_NODE,), record_controller=False,
                  setup=lambda node: clients.append(PartialAnswerer(node))) as run:
        client = clients[0]
        run.spin_until(lambda: len(client.received) > 60, 60, '60 steps')
        run.spin_until(lambda: run.diag(SIM_NODE).get('step', 0) > 60, 60, 'diagnostics')
        diag = run.diag(SIM_NODE)
        log = run.log()
    received = client.received
    ks = [k for k, _, _ in received]
    assert ks == list(range(len(ks))), 'a step was skipped or repeated'
    for k, effort, _ in received[1:]:
        expected = client.command(k - 1) if not client.skips(k - 1) else 0.0
        assert effort == max(-10.0, min(10.0, expected)), f'step {k}: {effort} V'
    skipped = [k for k in range(diag['step']) if client.skips(k)]
    assert diag['watchdog_events'] == len(skipped)
    assert log.count('no motor_voltage answer to step') >= len(skipped) - 1
    waits = [t1 - t0 for (k, _, t0), (_, _, t1) in zip(received, received[1:], strict=False)
             if client.skips(k)]
    assert min(waits) >= timeout * 0.95, f'waited only {min(waits):.3f} s'
    # Bit for bit the arm of the in-process plant under the same voltages.
    plant = Plant(NOMINAL, (HANGING[0], 0.0, HANGING[1], 0.0))
    for k, x in enumerate(run.states[:len(received)]):
        assert x[0] == k * DT_NS
        np.testing.assert_array_equal(x[1], plant.state())
        plant.step(0.0 if client.skips(k) else client.command(k), DT_NS * 1e-9)
    print(f'\nlockstep watchdog: {len(waits)} missing answers, waited '
          f'{np.mean(waits):.3f} s each (lockstep_timeout {timeout} s)')
    assert_no_crash_in(log)
