"""No orphans: what a starter started ends with it, and the suite finds what is left.

The nodes and the live view of ``scripts/start_graph.py`` stop within 2 s of the starter
being killed with SIGKILL, in real time and in lockstep, also while they are still
starting (`pendubot_lab.rig.die_with_parent`, ``node_tools.watch_parent``); a recorder a
starter started closes its recording and ends too. The end-of-session
check of `testkit.processes` finds a project process this session left running, and only that.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
import pytest

from pendubot_lab.rig.die_with_parent import NOT_STARTED
from pendubot_lab.rig.launcher import DIE_WITH_PARENT
from pendubot_msgs_py.node_tools import PARENT_PID_ENV

from testkit.processes import (
    SESSION_ENV,
    children_of,
    describe,
    drain,
    gone_within,
    kill_all,
    leftover_processes,
    spawn,
    stop_group,
)
from testkit.rig import ORPHAN_BUDGET, SCRIPT, node_pids
from testkit.waiting import read_until

pytestmark = pytest.mark.graph

SLEEPER = 'import sys, time; print("ready", flush=True); time.sleep(float(sys.argv[1]))'


@pytest.mark.parametrize(('clock', 'view'), [('realtime', False), ('lockstep', False),
                                             ('realtime', True), ('lockstep', True)])
def test_every_process_of_a_sigkilled_starter_is_gone_within_2_s(clock: str,
                                                                 view: bool) -> None:
    args = ['--clock', clock] + (['--view', '--view-port', '0'] if view else [])
    starter = spawn([sys.executable, str(SCRIPT), *args], stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT, text=True, bufsize=1)
    pids: list[int] = []
    try:
        nodes = node_pids(read_until(starter, r'started ', 30))
        assert len(nodes) == 3
        lines = read_until(starter, r'^t=.*phase=', 90)  # the loop runs
        if view and not any('to Foxglove on' in line for line in lines):
            read_until(starter, r'to Foxglove on', 30)
        pids = children_of(starter.pid)
        assert set(nodes.values()) <= set(pids)
        assert len(pids) == 3 + view, f'children {pids}, nodes {nodes}'
        os.kill(starter.pid, signal.SIGKILL)
        drain(starter)
        took, left = gone_within(pids, ORPHAN_BUDGET)
        assert not left, f'still running {ORPHAN_BUDGET} s after the starter was killed: ' \
            f'{describe(left)}'
        print(f'\n{clock}{" --view" if view else ""}: all {len(pids)} gone in {took:.2f} s')
    finally:
        stop_group(starter)
        kill_all(pids)


def test_nodes_still_starting_when_the_starter_is_killed_stop_too() -> None:
    starter = spawn([sys.executable, str(SCRIPT), '--clock', 'lockstep', '--view',
                     '--view-port', '0', '--quiet'], stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT, text=True, bufsize=1)
    pids: list[int] = []
    try:
        read_until(starter, r'started ', 30)  # printed once the processes exist
        pids = children_of(starter.pid)
        os.kill(starter.pid, signal.SIGKILL)
        drain(starter)
        assert len(pids) == 4, pids
        took, left = gone_within(pids, ORPHAN_BUDGET)
        assert not left, f'still running {ORPHAN_BUDGET} s after the starter was killed: ' \
            f'{describe(left)}'
        print(f'\nkilled while starting: all {len(pids)} gone in {took:.2f} s')
    finally:
        stop_group(starter)
        kill_all(pids)


STARTS_A_RECORDER = textwrap.dedent("""
    import sys, time
    from pendubot_lab.rig.launcher import start_child
    recorder = start_child([sys.executable, sys.argv[1], '--output', sys.argv[2]])
    print(recorder.pid, flush=True)
    time.sleep(60)
""")


def test_a_recorder_a_starter_started_closes_its_recording_and_ends_with_it(
        tmp_path: Path) -> None:
    bag = tmp_path / 'run'
    starter = spawn([sys.executable, '-c', STARTS_A_RECORDER, str(SCRIPT.with_name('record.py')),
                     str(bag)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                    bufsize=1)
    recorder = int(starter.stdout.readline())
    try:
        read_until(starter, r'recording to', 30)
        os.kill(starter.pid, signal.SIGKILL)
        drain(starter)
        took, left = gone_within([recorder], ORPHAN_BUDGET)
        assert not left, f'the recorder still runs {ORPHAN_BUDGET} s after its starter was killed'
    finally:
        stop_group(starter)
        kill_all([recorder])
    with open(bag / f'{bag.name}_0.mcap', 'rb') as f:
        assert make_reader(f).get_summary() is not None, 'the recording was not closed'
    assert (bag / 'metadata.yaml').exists() and bag.with_suffix('.csv').exists()
    print(f'\nrecorder gone in {took:.2f} s, its recording closed')


def test_die_with_parent_arms_the_signal_and_starts_nothing_without_its_parent(
        tmp_path: Path) -> None:
    guard = [sys.executable, '-I', '-S', str(DIE_WITH_PARENT)]
    show = ('import ctypes; s = ctypes.c_int(); '
            'ctypes.CDLL(None).prctl(2, ctypes.byref(s), 0, 0, 0); print(s.value)')
    armed = subprocess.run([*guard, str(os.getpid()), str(int(signal.SIGTERM)),
                            sys.executable, '-c', show], capture_output=True, text=True,
                           timeout=30)
    assert (armed.returncode, armed.stdout.strip()) == (0, str(int(signal.SIGTERM)))
    # Its parent is this process, not pid 1: as if the parent had gone before the prctl.
    marker = tmp_path / 'ran'
    orphan = subprocess.run([*guard, '1', str(int(signal.SIGTERM)), 'touch', str(marker)],
                            capture_output=True, text=True, timeout=30)
    assert orphan.returncode == NOT_STARTED and not marker.exists()


REENTERED = textwrap.dedent("""
    import signal, threading
    from pendubot_msgs_py.node_tools import SignalStop
    stop = SignalStop()
    done = threading.Event()
    def signalled_inside_set():
        with stop._cond:  # as if the signal came while set() held the Event's lock
            stop._on_signal(signal.SIGTERM, None)
        done.set()
    threading.Thread(target=signalled_inside_set, daemon=True).start()
    print('ok' if done.wait(5) and stop.why == 'SIGTERM' else 'deadlocked', flush=True)
""")


def test_a_signal_that_comes_while_the_stop_is_being_set_does_not_deadlock() -> None:
    out = subprocess.run([sys.executable, '-c', REENTERED], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.strip() == 'ok', out.stdout + out.stderr


WATCHED = textwrap.dedent("""
    import sys, time
    from pendubot_msgs_py.node_tools import SignalStop, watch_parent
    stop = SignalStop()
    watch_parent(stop)
    print('ready', flush=True)
    if sys.argv[1] == 'obey':
        stop.wait(30)
        print(stop.why, flush=True)
    else:
        time.sleep(30)  # a shutdown that hangs
""")


@pytest.mark.parametrize('behaviour', ['obey', 'hang'])
def test_watch_parent_stops_a_process_whose_named_parent_ends(behaviour: str) -> None:
    """The named parent need not be the direct one; a process that does not stop is killed
    (SIGALRM) ORPHAN_EXIT_GRACE after its parent ended."""
    parent = spawn([sys.executable, '-c', SLEEPER, '30'], stdout=subprocess.PIPE, text=True)
    assert parent.stdout.readline().strip() == 'ready'
    env = {**os.environ, PARENT_PID_ENV: str(parent.pid)}
    child = spawn([sys.executable, '-c', WATCHED, behaviour], stdout=subprocess.PIPE,
                  text=True, env=env)
    assert child.stdout.readline().strip() == 'ready'
    time.sleep(0.3)
    assert child.poll() is None, 'stopped while its parent ran'
    t0 = time.monotonic()
    stop_group(parent, signal.SIGKILL)
    out, _ = child.communicate(timeout=10)
    took = time.monotonic() - t0
    if behaviour == 'obey':
        assert (child.returncode, out.strip()) == (0, 'parent gone')
        assert took < 1.0
    else:
        assert child.returncode == -signal.SIGALRM
        assert took < 2.0


ASKED_TO_STOP = textwrap.dedent("""
    import os, signal, sys, time
    from pendubot_msgs_py.node_tools import SignalStop, watch_parent
    watch = watch_parent(SignalStop())
    def on_signal(signum, frame):  # what the node's stop sees when the signal comes
        with open(sys.argv[1], 'w') as f:
            f.write(repr(watch.gone()))
        os._exit(0)
    signal.signal(signal.SIGTERM, on_signal)
    print('ready', flush=True)
    time.sleep(30)
""")
STARTS_IT = textwrap.dedent("""
    import sys, threading
    from pendubot_lab.rig.launcher import start_child
    for _ in range(4):  # a starter runs threads of its own besides the main one
        threading.Thread(target=lambda: [sum(range(100)) for _ in iter(int, 1)],
                         daemon=True).start()
    child = start_child([sys.executable, '-c', sys.argv[1], sys.argv[2]], stdout=-1, text=True)
    print(child.stdout.readline().strip(), child.pid, flush=True)
    threading.Event().wait(60)
""")


def test_the_parent_death_signal_finds_the_parent_gone(tmp_path: Path) -> None:
    """The kernel sends the parent-death signal as the starter's main thread ends, while its
    other threads may still be torn down and this process is handed to one of them (so
    ``getppid`` still names the starter): `ParentWatch.gone` must say gone already then,
    or the node shuts down as if told to by a living starter. Five kills of a starter with
    threads (one with the old ``getppid`` test found it alive in 7 of 10)."""
    for i in range(5):
        out = tmp_path / f'seen{i}'
        starter = spawn([sys.executable, '-c', STARTS_IT, ASKED_TO_STOP, str(out)],
                        stdout=subprocess.PIPE, text=True)
        try:
            ready, pid = starter.stdout.readline().split()
            assert ready == 'ready'
            os.kill(starter.pid, signal.SIGKILL)
            took, left = gone_within([int(pid)], 10.0)
            assert not left, f'the watched process still runs: {describe(left)}'
            seen = out.read_text()
        finally:
            stop_group(starter)
        assert seen == 'True', f'kill {i + 1}: the parent was not gone when its signal came'


def test_the_leftover_check_finds_this_sessions_project_processes_only() -> None:
    marker = os.environ[SESSION_ENV]
    mine = spawn([sys.executable, '-c', SLEEPER, '30', 'pendubot_sim'],
                 stdout=subprocess.PIPE, text=True)
    other = spawn([sys.executable, '-c', SLEEPER, '30', 'pendubot_sim'],
                  stdout=subprocess.PIPE, text=True,
                  env={**os.environ, SESSION_ENV: 'another-session'})
    unrelated = spawn([sys.executable, '-c', SLEEPER, '30'], stdout=subprocess.PIPE,
                      text=True)
    for proc in (mine, other, unrelated):
        assert proc.stdout.readline().strip() == 'ready'
    found = leftover_processes(marker)
    assert mine.pid in found and 'pendubot_sim' in found[mine.pid]
    assert other.pid not in found and unrelated.pid not in found
    assert os.getpid() not in found
    stop_group(mine)
    assert mine.pid not in leftover_processes(marker)


LEAVES_ONE = textwrap.dedent("""
    import subprocess, sys
    def test_leaves_a_node_running(tmp_path):
        proc = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)',
                                 'pendubot_observer'], start_new_session=True)
        (tmp_path.parent.parent / 'pid').write_text(str(proc.pid))
""")


def test_a_session_that_leaves_a_project_process_running_fails(tmp_path: Path) -> None:
    (tmp_path / 'test_leaves.py').write_text(LEAVES_ONE)
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(Path(__file__).parent), os.environ.get('PYTHONPATH', '')])}
    inner = subprocess.run(
        [sys.executable, '-m', 'pytest', '-p', 'testkit.processes', '-p', 'no:cacheprovider',
         '--basetemp', str(tmp_path / 'base'), '-q', 'test_leaves.py'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    pid = int((tmp_path / 'pid').read_text())
    try:
        assert inner.returncode == pytest.ExitCode.TESTS_FAILED, inner.stdout + inner.stderr
        assert '1 passed' in inner.stdout
        assert f'pid {pid}: ' in inner.stdout and 'pendubot_observer' in inner.stdout
        took, left = gone_within([pid], 2.0)
        assert not left, 'the check did not end the process it found'
    finally:
        kill_all([pid])
