"""Stale estimates in the real graph: the controller stops driving, then recovers.

The observer is stopped (SIGSTOP) while the arm balances in real time: within
``estimate_timeout`` the controller commands 0 V, stops publishing and reports its
estimates stale on /diagnostics. When the observer runs again (SIGCONT; it restarts its
estimate at the measurement after the gap) the supervisor settles the arm and swings it
up afresh: settle -> swing_up -> balance.
"""

from __future__ import annotations

from pathlib import Path
import signal
import time

from diagnostic_msgs.msg import DiagnosticStatus
import pytest

from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

from testkit.faults import (
    FaultRun,
    assert_no_crash_in,
    assert_undriven_from,
    first_balance_after,
    phases_after,
    realtime,
)
from testkit.graph import upright_error, wait_balanced

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_controller_commands_0_v_on_stale_estimates_and_swings_up_afresh(
        tmp_path: Path) -> None:
    with FaultRun(realtime(), tmp_path / 'nodes.log', record_loop=True) as run:
        wait_balanced(run, 0, 2.0, 120)
        run.wait_diag(CONTROLLER_NODE, lambda d: d.get('estimates_stale') is False, 60,
                      'controller diagnostics')
        run.kill(OBSERVER_NODE, signal.SIGSTOP)
        try:
            stopped_at = time.monotonic()
            run.wait_diag(CONTROLLER_NODE, lambda d: d.get('estimates_stale') is True, 60,
                          'the controller to report stale estimates')
            assert run.status(CONTROLLER_NODE).level == DiagnosticStatus.ERROR
            assert 'estimates stale' in run.status(CONTROLLER_NODE).message
            run.spin_for(0.5)
            last_t, last_v = run.voltages[-1]
            assert last_v == 0.0, f'the last command was {last_v} V'
            react = last_t - stopped_at
            assert react < 2.0, f'0 V only {react:.2f} s after the estimates stopped'
            n = len(run.voltages)
            run.spin_for(0.5)
            assert len(run.voltages) == n, 'the controller kept commanding without estimates'
            assert_undriven_from(run, time.time_ns())  # the 0 V went out 0.5 s ago or more
            samples = run.diag(CONTROLLER_NODE)['samples']
        finally:
            run.kill(OBSERVER_NODE, signal.SIGCONT)
        resumed_ns = run.states[-1][0]
        run.wait_diag(CONTROLLER_NODE, lambda d: d.get('estimates_stale') is False, 60,
                      'fresh estimates in the diagnostics')
        wait_balanced(run, resumed_ns, 2.0, 120)
        assert upright_error(run.states[-1][1]) < 0.2
        phases = phases_after(run, resumed_ns)
        # it settles, then swings up afresh: a throw that misses is settled and thrown again
        first_balance = phases.index('balance')
        assert phases[:2] == ['settle', 'swing_up'], phases
        assert set(phases[:first_balance]) == {'settle', 'swing_up'}, phases
        back = first_balance_after(run, resumed_ns)
        assert run.diag(CONTROLLER_NODE)['samples'] > samples
        assert run.diag(SIM_NODE)['watchdog_events'] >= 1
        print(f'\nstale estimates: 0 V {react * 1e3:.0f} ms after the observer stopped '
              f'(wall clock, as seen here); balance again {(back - resumed_ns) * 1e-9:.1f} s '
              'after it resumed')
        assert_no_crash_in(run.log())
