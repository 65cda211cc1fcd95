"""The rig's services on the real graph, in both clock modes: the sim's ``reset`` puts the
arm at rest in its initial state at the next step (time running on) and the supervisor
recovers as from a fall; the controller's ``enable`` false applies 0 V from the next sample
(idle on controller_state and /diagnostics), a repeat is answered without change, true
settles and swings up again. Both are called as a user does, with scripts/param_tool.py."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticStatus
import pytest

from pendubot_lab.rig.launcher import GraphOptions
from pendubot_model.model import HANGING
from pendubot_msgs_py.names import CONTROLLER_NODE, SIM_NODE

from testkit.faults import FaultRun, assert_no_crash_in, realtime
from testkit.graph import GraphRun, wait_balanced
from testkit.rig import REPO_ROOT, domain_id

pytestmark = [pytest.mark.graph, pytest.mark.slow]

PARAM_TOOL = REPO_ROOT / 'scripts' / 'param_tool.py'
REST = (HANGING[0], 0.0, HANGING[1], 0.0)


def param_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(PARAM_TOOL), '--domain-id', str(domain_id()),
                           '--timeout', '20', *args], capture_output=True, text=True,
                          timeout=120)


def options(clock: str) -> GraphOptions:
    if clock == 'realtime':
        return realtime(domain_id=domain_id())
    return GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6,
                        domain_id=domain_id())


def newest_stamp(run: GraphRun) -> int:
    """[ns] the newest sample the probe has seen (the controller answered it)."""
    return run.controller[-1]['stamp_ns']


@pytest.mark.parametrize('clock', ['lockstep', 'realtime'])
def test_reset_puts_the_arm_at_rest_at_the_next_step_and_it_is_swung_up_again(
        tmp_path: Path, clock: str) -> None:
    with FaultRun(options(clock), tmp_path / 'nodes.log') as run:
        wait_balanced(run, 0, 1.0, 120)
        before = newest_stamp(run)
        done = param_tool('reset')
        assert done.returncode == 0, done.stderr
        assert 'at rest' in done.stdout
        run.spin_until(lambda: any(s > before and tuple(x) == REST for s, x in run.states),
                       60, 'a sample of the arm at rest in its initial state')
        stamps = [s for s, _ in run.states]
        at = next(i for i, (s, x) in enumerate(run.states) if s > before and tuple(x) == REST)
        dt = stamps[1] - stamps[0]
        assert stamps[at] - stamps[at - 1] == dt  # time runs on, one sample later
        assert run.states[at - 1][1][2] != 0.0  # it came from the balance
        reset_ns = stamps[at]
        run.spin_until(lambda: any(c['stamp_ns'] > reset_ns and c['phase'] == 'settle'
                                   for c in run.controller), 60, 'the settle after the reset')
        wait_balanced(run, reset_ns, 1.0, 180)
        run.wait_diag(SIM_NODE, lambda d: d.get('resets') == 1, 10, 'the reset on /diagnostics')
        assert_no_crash_in(run.log())


@pytest.mark.parametrize('clock', ['lockstep', 'realtime'])
def test_disabled_the_controller_applies_0_v_idle_and_enabled_it_swings_up_again(
        tmp_path: Path, clock: str) -> None:
    with FaultRun(options(clock), tmp_path / 'nodes.log') as run:
        wait_balanced(run, 0, 1.0, 120)
        before = newest_stamp(run)
        done = param_tool('enable', 'false')
        assert done.returncode == 0 and '0 V from the next sample' in done.stdout, done.stderr
        run.spin_until(lambda: any(c['stamp_ns'] > before and c['phase'] == 'idle'
                                   for c in run.controller), 60, 'the idle phase')
        first_idle = next(c['stamp_ns'] for c in run.controller
                          if c['stamp_ns'] > before and c['phase'] == 'idle')
        run.spin_until(lambda: newest_stamp(run) > first_idle + 500_000_000, 60, '0.5 s idle')
        idle = [c for c in run.controller if c['stamp_ns'] >= first_idle]
        assert {c['phase'] for c in idle} == {'idle'}
        assert {(c['voltage'], c['disturbance']) for c in idle} == {(0.0, 0.0)}
        diag = run.wait_diag(CONTROLLER_NODE, lambda d: d.get('enabled') is False, 10,
                             'enabled=false on /diagnostics')
        assert run.status(CONTROLLER_NODE).message == 'idle', diag
        assert run.status(CONTROLLER_NODE).level == DiagnosticStatus.OK
        again = param_tool('enable', 'false')
        assert again.returncode == 0 and 'already' in again.stdout, again.stderr
        on = param_tool('enable', 'true')
        assert on.returncode == 0 and 'swung up again' in on.stdout, on.stderr
        enabled_at = newest_stamp(run)
        wait_balanced(run, enabled_at, 1.0, 240)
        phases = [c['phase'] for c in run.controller if c['stamp_ns'] > enabled_at]
        assert phases.index('settle') < phases.index('swing_up') < phases.index('balance')
        assert_no_crash_in(run.log())


def test_a_call_to_a_rig_that_is_not_there_says_so() -> None:
    done = param_tool('--timeout', '1', 'reset', '/no_such_rig/pendubot_sim')
    assert done.returncode == 2
    assert 'not found' in done.stderr
