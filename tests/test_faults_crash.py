"""Crash and restart: kill -9 one node while the arm balances; the rest stay up and safe.

After the kill the other two nodes keep running, command or apply 0 V and log no
exception; starting the killed node again (and nothing else) brings the rig back to
balance. `scripts/start_graph.py --restart` does that restart by itself and says so.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
import signal
import time

import numpy as np
import pytest

from pendubot_lab.rig.launcher import NODES, GraphOptions
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

from testkit.faults import (
    FaultRun,
    assert_no_crash_in,
    assert_undriven_from,
    phases_after,
    realtime,
)
from testkit.graph import upright_error, wait_balanced
from testkit.processes import alive
from testkit.rig import node_pids, start
from testkit.waiting import read_until

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def assert_safe(run: FaultRun, victim: str, killed_at: float) -> None:
    """With the victim dead, nothing drives the arm."""
    if victim != CONTROLLER_NODE:
        # No estimates: the controller commands 0 V once and says its estimates are stale.
        run.wait_allowing_dead(lambda: bool(run.diag(CONTROLLER_NODE).get('estimates_stale')),
                               15, 'stale estimates reported')
        t, v = run.voltages[-1]
        assert v == 0.0 and t > killed_at, f'last command {v} V'
    if victim != SIM_NODE:
        # The sim runs on and applies 0 V: the controller's 0 V (0.2 s without estimates)
        # or its own watchdog (50 ms without commands), both long past.
        assert_undriven_from(run, time.time_ns(), samples=200)


def caught_again(phases: list[str]) -> bool:
    """Whether a fresh swing-up has ended in balance."""
    return 'swing_up' in phases and 'balance' in phases[phases.index('swing_up'):]


def seen_since(run: FaultRun, t0_ns: int) -> str:
    """What the probe took from stamp ``t0_ns`` on, for a failure's message: samples per
    topic, the controller's phases, each node's newest diagnostics and the log's end."""
    lines = [f'since the restart: true_state {sum(t >= t0_ns for t, _ in run.states)}, '
             f'encoders {sum(t >= t0_ns for t, _ in run.encoders)}, '
             f'controller_state {sum(c["stamp_ns"] >= t0_ns for c in run.controller)}; '
             f'phases {phases_after(run, t0_ns)}']
    lines += [f'{node}: {run.status(node).message if run.status(node) else None} '
              f'{run.diag(node)}' for node in NODES]
    return '\n'.join(lines + ['log:', *run.log().splitlines()[-30:]])


@pytest.mark.parametrize('victim', NODES)
def test_kill_9_one_node_while_balancing_and_restart_it(victim: str, tmp_path: Path) -> None:
    with FaultRun(realtime(), tmp_path / 'nodes.log', record_loop=True) as run:
        wait_balanced(run, 0, 2.0, 120)
        others = {n: pid for n, pid in run.alive().items() if n != victim}
        assert run.kill(victim) == -signal.SIGKILL
        killed_at = time.monotonic()
        run.spin_allowing_dead(1.0)
        assert_safe(run, victim, killed_at)
        assert {n: pid for n, pid in run.alive().items() if n != victim} == others, \
            'another node died'
        restart_ns = run.states[-1][0]
        restarted_at = time.monotonic()
        run.restart(victim)
        try:
            run.spin_until(lambda: caught_again(phases_after(run, restart_ns)), 120,
                           'balance again')
        except RuntimeError as err:
            raise AssertionError(f'{err}\n{seen_since(run, restart_ns)}') from None
        recovery = time.monotonic() - restarted_at
        wait_balanced(run, restart_ns, 2.0, 120)
        assert upright_error(run.states[-1][1]) < 0.2
        assert {n: pid for n, pid in run.alive().items() if n != victim} == others
        print(f'\nkill -9 {victim}: balance again {recovery:.1f} s (wall) after its restart, '
              f'phases {phases_after(run, restart_ns)}')
        assert_no_crash_in(run.log())


def test_lockstep_sim_restart_is_followed_from_its_new_clock(tmp_path: Path) -> None:
    """A restarted lockstep sim starts again at t = 0 hanging still: observer and controller
    drop its first samples as going backwards, follow the new clock after ten (each missing
    answer costs ``lockstep_timeout``, step 0 ``lockstep_start_timeout``) and swing up
    afresh."""
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6,
                        node_params={SIM_NODE: {'lockstep_timeout': 0.3,
                                                'lockstep_start_timeout': 1.0}})
    with FaultRun(opts, tmp_path / 'nodes.log') as run:
        run.run_for(2.0, timeout=60)
        assert run.phase() == 'balance'
        run.kill(SIM_NODE)
        n_states, n_ctl = len(run.states), len(run.controller)
        run.restart(SIM_NODE)

        def restarted_at(records: list, start: int, stamp: Callable) -> int | None:
            """Index of the first record of the new clock (its stamp went back)."""
            for i in range(max(start, 1), len(records)):
                if stamp(records[i]) < stamp(records[i - 1]):
                    return i
            return None

        def new_states() -> list:
            i = restarted_at(run.states, n_states, lambda s: s[0])
            return [] if i is None else run.states[i:]

        run.spin_until(lambda: len(new_states()) > 2000, 120, '4 s after the restart')
        new = new_states()
        assert new[0][0] == 0, 'the restarted sim did not start at t = 0'
        stamps = np.array([s for s, _ in new])
        assert np.all(np.diff(stamps) == 2_000_000)
        i = restarted_at(run.controller, n_ctl, lambda c: c['stamp_ns'])
        assert i is not None, 'the controller never followed the new clock'
        phases = [c['phase'] for c in run.controller[i:]]
        first = [c['stamp_ns'] for c in run.controller[i:i + 1]]
        # The observer follows from the 10th sample (k = 9), the controller from the 10th
        # estimate (k = 18); the 18 samples before are answered by the sim's watchdog.
        assert first and min(first) == 18 * 2_000_000, f'followed from {min(first or [0])} ns'
        assert 'settle' in phases and phases[-1] == 'balance', set(phases)
        assert upright_error(new[-1][1]) < 0.2
        run.wait_diag(OBSERVER_NODE, lambda d: d.get('dropped_encoders', 0) >= 9, 60,
                      'the dropped samples in the observer diagnostics')
        run.wait_diag(SIM_NODE, lambda d: d.get('watchdog_events', 0) >= 18, 60,
                      'the missing answers in the sim diagnostics')
        assert_no_crash_in(run.log())


def test_starter_restart_brings_a_dead_node_back_and_reports_it() -> None:
    proc = start('--clock', 'realtime', '--disturbance', '-1.6', '--restart')
    pids: dict[str, int] = {}
    new_pid = None
    try:
        pids = node_pids(read_until(proc, r'started ', 30))
        read_until(proc, r'phase=balance', 60)
        time.sleep(1.0)
        os.kill(pids[OBSERVER_NODE], signal.SIGKILL)
        lines = read_until(proc, r'pendubot_observer died \(exit code -9\); restarted it', 60)
        new_pid = int(lines[-1].split('(pid ')[1].split(',')[0])
        assert 'restart 1)' in lines[-1]
        assert new_pid != pids[OBSERVER_NODE] and alive(new_pid)
        assert alive(pids[SIM_NODE]) and alive(pids[CONTROLLER_NODE])
        read_until(proc, r'phase=settle', 30)
        read_until(proc, r'phase=balance', 60)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not [p for p in [*pids.values(), new_pid] if p and alive(p)], 'a node outlived it'
