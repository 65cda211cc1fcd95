"""Isolation: graphs on one machine see only their own domain and namespace.

By default a graph discovers only on this machine and runs on the domain it is given.
Two lockstep graphs at once, in different domains or in different namespaces of one
domain, each follow the in-process loop sample for sample: neither disturbs the other.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
import fcntl
import os
from pathlib import Path
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.isolation import DOMAIN_ID_RANGE, LOCK_DIR
from pendubot_lab.rig.launcher import GraphOptions, GraphProcesses
from pendubot_msgs_py.names import CLOCK_TOPIC, CONTROLLER_NODE, ENCODERS_TOPIC, SIM_NODE

from testkit.faults import FaultRun, assert_diagnostics_follow, assert_follows
from testkit.waiting import wait_until

pytestmark = [pytest.mark.graph, pytest.mark.slow]

SECONDS = 4.0


@contextmanager
def another_domain() -> Iterator[int]:
    """A second free domain id, locked the way isolation.claim_free_domain_id does."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for domain_id in range(DOMAIN_ID_RANGE[0], DOMAIN_ID_RANGE[1] + 1):
        f = open(LOCK_DIR / f'{domain_id}.lock', 'a+b')  # noqa: SIM115 (closed below)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        try:
            yield domain_id
        finally:
            f.close()
        return
    pytest.skip('no free ROS domain id')


def session_domain() -> int:
    return int(os.environ.get('ROS_DOMAIN_ID', '0'))


def environ_of(pid: int, timeout: float = 30.0) -> dict[str, str]:
    """The environment of a running process. A process that has just been started may
    not show it yet (an empty /proc/PID/environ until its exec is done): wait for it."""
    env: dict[str, str] = {}

    def shown() -> bool:
        with open(f'/proc/{pid}/environ', 'rb') as f:
            items = f.read().split(b'\0')
        env.update(item.decode().split('=', 1) for item in items if b'=' in item)
        return bool(env)

    wait_until(shown, timeout)
    return env


def reference(mode: str, seconds: float):
    return simulate(LoopConfig(duration=seconds, supervisor=SupervisorSettings(
        integrator_mode=mode, disturbance_voltage=-1.6)))


def run_two(tmp_path: Path, a: GraphOptions, b: GraphOptions) -> list[FaultRun]:
    """Run two lockstep graphs at the same time, each for SECONDS of simulated time or more.

    Both probes are up before either graph starts, and both are spun in turn throughout.
    """
    runs = [FaultRun(a, tmp_path / 'a.log', record_controller=False, autostart=False),
            FaultRun(b, tmp_path / 'b.log', record_controller=False, autostart=False)]
    with ExitStack() as stack:
        for run in runs:
            stack.enter_context(run)
        for run in runs:
            run.start()
        def spin_both() -> None:
            for r in runs:
                assert not r.graph.dead(), f'a node died: {r.graph.dead()}'
                r.spin_a_little(0.005)

        # Run until each sim has reported (1 Hz, wall clock) two snapshots past SECONDS.
        assert wait_until(lambda: all(
            sum(step >= SECONDS * 500 for step, _, _ in r.sim_snapshots) >= 2 for r in runs),
            120, spin_both), 'the two graphs did not both run'
        for r in runs:
            # The controller reports on sim time; the probe may have matched its
            # /diagnostics publisher only after the first reports.
            r.wait_diag(CONTROLLER_NODE, lambda d: 'mode' in d, 30, 'controller diagnostics')
            r.clock_publishers = [
                i.node_name for i in r.node.get_publishers_info_by_topic(CLOCK_TOPIC)]
    return runs


def assert_follows_in_process(run: FaultRun, mode: str) -> None:
    """Every true_state sample the probe took, and every sim /diagnostics snapshot."""
    last = max([step for step, _, _ in run.sim_snapshots] + [run.states[-1][0] // 2_000_000])
    ref = reference(mode, last * 0.002)
    assert_follows(run, ref, f'the {mode} graph', min_share=0.1)
    assert assert_diagnostics_follow(run, ref, f'the {mode} graph') >= 2
    assert run.diag(CONTROLLER_NODE)['mode'] == mode


def test_a_graph_discovers_on_localhost_only_and_uses_its_domain() -> None:
    with another_domain() as domain:
        # A lockstep sim that waits for a recorder that never comes: idle, not looping.
        opts = GraphOptions(clock='lockstep', domain_id=domain, node_params={
            SIM_NODE: {'wait_for_true_state_subscribers': 5}})
        graph = GraphProcesses(opts)
        contexts = []
        try:
            graph.start()
            for pid in graph.pids().values():
                env = environ_of(pid)
                assert env['ROS_DOMAIN_ID'] == str(domain)
                assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
            nodes = {}
            for d in (domain, session_domain()):
                ctx = Context()
                rclpy.init(context=ctx, domain_id=d)
                contexts.append(ctx)
                nodes[d] = Node('isolation_probe', context=ctx)
            assert wait_until(lambda: nodes[domain].count_publishers('/' + ENCODERS_TOPIC),
                              30), 'the graph never showed up in its domain'
            time.sleep(2.0)  # time enough to be discovered elsewhere, were it to be
            assert nodes[session_domain()].count_publishers('/' + ENCODERS_TOPIC) == 0
            assert graph.dead() == {}
        finally:
            graph.stop()
            for ctx in contexts:
                rclpy.shutdown(context=ctx)


def test_two_lockstep_graphs_in_different_domains_do_not_interfere(tmp_path: Path) -> None:
    with another_domain() as domain:
        a = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6)
        b = GraphOptions(clock='lockstep', mode='integral', disturbance=-1.6,
                         domain_id=domain)
        run_a, run_b = run_two(tmp_path, a, b)
    assert_follows_in_process(run_a, 'conditional')
    assert_follows_in_process(run_b, 'integral')


def test_two_lockstep_graphs_in_one_domain_different_namespaces(tmp_path: Path) -> None:
    a = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6,
                     namespace='rig_a')
    b = GraphOptions(clock='lockstep', mode='integral', disturbance=-1.6, namespace='rig_b')
    run_a, run_b = run_two(tmp_path, a, b)
    assert_follows_in_process(run_a, 'conditional')
    assert_follows_in_process(run_b, 'integral')
    # Each rig's simulated time is its own: no sim publishes the shared /clock.
    assert run_a.clock_publishers == [] and run_b.clock_publishers == []
