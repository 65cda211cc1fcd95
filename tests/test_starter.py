"""scripts/start_graph.py as a user runs it: status, stopping, a dead node."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest

from pendubot_lab.rig.status_monitor import LATE_WARN_INTERVAL, LateWatch, StatusMonitor
from pendubot_msgs_py.diagnostics import rig_hardware_id, status_name
from pendubot_msgs_py.names import CONTROLLER_NODE, DIAGNOSTIC_TASKS

from testkit.inprocess import rclpy_context
from testkit.processes import alive
from testkit.rig import SCRIPT, node_pids, start
from testkit.waiting import read_until

pytestmark = pytest.mark.graph


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_every_node_within_5_s(sig: signal.Signals) -> None:
    proc = start('--clock', 'realtime')
    lines = read_until(proc, r'started ', 30)
    pids = node_pids(lines)
    assert set(pids) == {'pendubot_sim', 'pendubot_observer', 'pendubot_controller'}
    read_until(proc, r'phase=(swing_up|balance)', 60)  # the loop is closed
    t0 = time.monotonic()
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=10)
    assert time.monotonic() - t0 < 5.0
    assert proc.returncode == 0, out
    assert not [n for n, pid in pids.items() if alive(pid)], 'a node outlived the starter'


def test_status_line_and_duration_in_lockstep() -> None:
    proc = start('--clock', 'lockstep', '--mode', 'integral', '--disturbance', '-1.6',
                 '--duration', '3')
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out
    status = [line for line in out.splitlines() if line.startswith('t=')]
    assert any('phase=balance' in line and 'mode=integral' in line for line in status), out
    assert 'stopped (duration reached)' in out


def test_realtime_status_line_shows_the_rig_from_its_first_sample() -> None:
    # The sim waits for the loop and the status line before its first sample, so the line
    # counts from step 0 and shows the swing-up: the thesis's throw is caught 0.6 s in.
    proc = start('--clock', 'realtime', '--duration', '3')
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out
    status = [line for line in out.splitlines() if line.startswith('t=')]
    phases = [(float(re.search(r't=\s*([\d.]+) s', line).group(1)),
               re.search(r'phase=(\S+)', line).group(1)) for line in status]
    caught = next(t for t, phase in phases if phase == 'balance')
    # The line's t is the newest true_state's and its phase the newest controller_state's,
    # which in real time may be a few samples apart: the line began before the catch if its
    # first lines show the swing-up, at a t well before the catch.
    first_t, first_phase = phases[0]
    assert first_phase in ('?', 'swing_up') and first_t < 0.5, \
        f'the first line at t = {first_t} s reads {first_phase}: it began after the catch'
    assert {phase for t, phase in phases if t < caught} <= {'?', 'swing_up'}, out


def test_status_line_ends_with_what_the_controller_reports_while_it_is_not_ok() -> None:
    def report(level: bytes, message: str) -> DiagnosticArray:
        return DiagnosticArray(status=[DiagnosticStatus(
            level=level, message=message, hardware_id=rig_hardware_id(''),
            name=status_name(CONTROLLER_NODE, DIAGNOSTIC_TASKS[CONTROLLER_NODE]))])
    waiting = ('settle: settle for 16 s (bound 15 s): waiting for both links to rest '
               'hanging, within 0.10 rad for 1 s')
    with rclpy_context() as context:
        monitor = StatusMonitor(context=context)
        try:
            monitor.x = (-1.5, 0.0, 0.0, 0.0)
            monitor.state = {'phase': 'settle', 'mode': 'conditional', 'voltage': 0.1}
            plain = monitor.status_line()
            monitor._on_diagnostics(report(DiagnosticStatus.WARN, waiting))
            assert monitor.status_line() == f'{plain}  ! {waiting}'
            monitor._on_diagnostics(report(DiagnosticStatus.OK, 'swing_up'))
            assert monitor.status_line() == plain
        finally:
            monitor.destroy_node()


def test_starter_exits_non_zero_when_a_node_dies() -> None:
    proc = start('--clock', 'realtime', '--quiet')
    pids = node_pids(read_until(proc, r'started ', 30))
    time.sleep(2.0)
    os.kill(pids['pendubot_observer'], signal.SIGKILL)
    out, _ = proc.communicate(timeout=15)
    assert proc.returncode != 0
    assert 'pendubot_observer' in out and 'died' in out
    assert not [n for n, pid in pids.items() if alive(pid)]


def test_every_option_has_help_that_shows_its_default() -> None:
    out = subprocess.run([sys.executable, str(SCRIPT), '--help'], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    options = out[out.index('options:'):]
    entries = re.split(r'\n  (?=-)', options)[1:]  # one per option
    names = [e.split()[0].rstrip(',') for e in entries]
    assert {'--clock', '--law', '--mu', '--rate', '--duration', '--namespace', '--view',
            '--view-port', '--nice', '--restart', '--quiet', '--domain-id'} <= set(names)
    for entry in entries:
        if entry.startswith('-h'):
            continue
        text = ' '.join(entry.split())
        assert '(default: ' in text, f'no default shown: {text}'
        assert len(text.split('(default: ')[0].split()) >= 3, f'no help text: {text}'
    assert "(default: 'realtime')" in ' '.join(options.split())
    assert '(default: 8765)' in ' '.join(options.split())


@pytest.mark.unit
def test_late_watch_warns_above_one_percent_once_per_interval() -> None:
    watch = LateWatch(500.0, interval=60.0)

    def report(step: int, late: int, at: float) -> str | None:
        return watch.update({'step': str(step), 'late_samples': str(late)}, now=at)

    assert report(0, 0, 0.0) is None
    assert report(500, 5, 1.0) is None     # 1.0 % of a report: no
    warning = report(1000, 35, 2.0)        # 6.0 %: at once, counted from the first report
    assert warning and warning.startswith('warning: 35 of the last 1000 samples came late')
    assert '(3.5 %)' in warning and '--clock lockstep' in warning
    assert 'lower --rate' in warning and '500 Hz' in warning
    assert report(1500, 135, 3.0) is None  # still behind, but said a minute ago at most
    assert report(2000, 136, 61.0) is None  # 59 s after the warning: not yet
    warning = report(2500, 236, 62.0)      # behind again, a minute on: the count since
    assert warning and warning.startswith('warning: 201 of the last 1500 samples came late')
    assert report(3000, 336, 63.0) is None
    assert watch.update({'bad': 'report'}) is None


def test_realtime_starter_warns_within_5_s_when_samples_come_late() -> None:
    """A stopped controller answers no sample, so every sample is late on any machine.

    A machine that was already late during the start-up has had its warning then; the
    next comes only LATE_WARN_INTERVAL later, so the test waits for that one instead."""
    proc = start('--clock', 'realtime')
    pids: dict[str, int] = {}
    try:
        started = read_until(proc, r'started ', 30)
        pids = node_pids(started)
        before = started + read_until(proc, r'phase=(swing_up|balance)', 60)
        warned_before = any('came late' in line for line in before)
        os.kill(pids['pendubot_controller'], signal.SIGSTOP)
        t0 = time.monotonic()
        lines = read_until(proc, r'came late', 30 + LATE_WARN_INTERVAL * warned_before)
        delay = time.monotonic() - t0
        os.kill(pids['pendubot_controller'], signal.SIGCONT)
        warning = lines[-1]
        if not warned_before:
            assert delay < 5.0, f'warned only {delay:.1f} s after the samples started coming late'
        assert re.search(r'warning: \d+ of the last \d+ samples came late \(\d+\.\d %\)',
                         warning)
        assert '--clock lockstep' in warning and 'lower --rate' in warning
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0, out
    finally:
        if 'pendubot_controller' in pids:  # never leave it stopped, holding the pipe
            try:
                os.kill(pids['pendubot_controller'], signal.SIGCONT)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
