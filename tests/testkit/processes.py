"""Processes the tests start, and the check that none of the project's is left running.

`spawn` starts a process in a session (and process group) of its own and keeps it;
`stop_group` stops a whole group (SIGINT, then SIGKILL), and `stop_spawned`, which
conftest.py runs after every test (for the processes the test started) and at the end of
the session, stops every group `spawn` started that is still there. `gone_within` waits for
processes to end, `describe` says what one still running is doing.

As a pytest plugin (conftest.py registers it; ``-p testkit.processes`` for a session of its
own) it marks the session's environment with `SESSION_ENV`, which every process the tests
start inherits, and at the end of the session looks for processes of the project with that
mark still running (`leftover_processes`): it names them, kills them and fails the session.
Processes of other test sessions on the machine carry another mark and are left alone.

Fast DDS shared-memory segments: a process the kit kills (`stop_group`, `kill_all`) cannot
remove its own, so the kit notes what it holds before the kill and removes what it left
(dds_segments.py); at the end of the session, segments that appeared during it and that
nobody holds are removed too, and the session says how many there were before and after.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
import uuid

import pytest

from pendubot_lab.rig.dds_segments import SegmentNotes, remove_orphaned, segment_names

from testkit.waiting import wait_until

#: Environment variable marking the processes started by one test session.
SESSION_ENV = 'PENDUBOT_TEST_SESSION'
#: Executables of the project: the nodes and the tools (console scripts, scripts/<name>.py).
PROJECT_EXECUTABLES = frozenset({
    'pendubot_sim', 'pendubot_observer', 'pendubot_controller', 'start_graph', 'param_tool',
    'record', 'experiment', 'bench', 'view', 'soak', 'robustness', 'foxglove_layout', 'lab'})
#: [s] at the end of the session a process still stopping gets this long to go.
LEFTOVER_GRACE = 5.0

_spawned: list[subprocess.Popen] = []
#: The Fast DDS segments of the processes the tests kill, noted before each kill.
_killed_segments = SegmentNotes(interval=0.0)
#: The Fast DDS segments in /dev/shm when the session began.
_segments_before: set[str] = set()


def _running_with(field: int, value: int) -> list[int]:
    """The pids of the running processes whose /proc stat field ``field`` (after the name:
    0 state, 1 ppid, 2 pgrp) is ``value``."""
    found = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rpartition(')')[2].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        if int(fields[field]) == value and fields[0] not in ('Z', 'X'):
            found.append(int(stat.parent.name))
    return found


def group_pids(pgid: int) -> list[int]:
    """The pids of the running processes in process group ``pgid``."""
    return _running_with(2, pgid)


def note_segments(pids: list[int]) -> None:
    """Note the Fast DDS segments ``pids`` hold, before they are killed (`remove_left`)."""
    _killed_segments.note({str(pid): pid for pid in pids}, force=True)


def remove_left(pids: list[int]) -> list[str]:
    """Remove the segments noted for ``pids`` that nobody holds now (dds_segments.py)."""
    return [name for pid in pids for name in _killed_segments.remove(str(pid))]


def spawn(command: list[str], **popen_kw: object) -> subprocess.Popen:
    """``subprocess.Popen(command)`` in a new session; kept for `stop_spawned`."""
    proc = subprocess.Popen(command, start_new_session=True, **popen_kw)
    _spawned.append(proc)
    return proc


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (gone for every purpose but the
    process table)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rpartition(')')[2].split()[0] not in ('Z', 'X')
    except (FileNotFoundError, ProcessLookupError):
        return False


def stop_group(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10.0) -> None:
    """Stop the process group led by ``proc`` (``sig``, then SIGKILL after ``timeout`` s)
    and reap ``proc``. Its pipes are drained while it stops, so a full pipe never holds it.
    The Fast DDS segments a process of the group leaves (killed, it cannot remove them) are
    removed once the group is gone."""
    members = group_pids(proc.pid)
    note_segments(members)
    for signum in (sig, signal.SIGKILL):
        try:
            os.killpg(proc.pid, signum)
        except ProcessLookupError:
            break
        try:
            proc.communicate(timeout=timeout)
            break
        except subprocess.TimeoutExpired:
            pass
        except ValueError:  # its pipes were read to the end already
            try:
                proc.wait(timeout=timeout)
                break
            except subprocess.TimeoutExpired:
                pass
    try:  # anything else left in the group
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()
    gone_within(members, 2.0)
    remove_left(members)


def gone_within(pids: list[int], budget: float) -> tuple[float, list[int]]:
    """Wait until none of ``pids`` runs or ``budget`` s have passed: (seconds taken, the pids
    still running)."""
    t0 = time.monotonic()
    wait_until(lambda: not any(alive(p) for p in pids), budget, lambda: time.sleep(0.01))
    return time.monotonic() - t0, [p for p in pids if alive(p)]


def describe(pids: list[int]) -> str:
    """What each of ``pids`` is and where its threads wait (for a failure message)."""
    out = []
    for pid in pids:
        try:
            argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
            state = Path(f'/proc/{pid}/stat').read_text().rpartition(')')[2].split()[0]
            waits = sorted({(t / 'wchan').read_text() or '-'
                            for t in Path(f'/proc/{pid}/task').iterdir()})
        except (FileNotFoundError, ProcessLookupError):
            continue
        out.append(f'{pid} {" ".join(a.decode() for a in argv[:2])} state {state}, '
                   f'threads waiting in {", ".join(waits)}')
    return '; '.join(out)


def drain(proc: subprocess.Popen) -> None:
    """Read the rest of ``proc``'s output in a thread (its children may still write to the
    pipe, and must not block on it)."""
    threading.Thread(target=proc.stdout.read, daemon=True).start()


def kill_all(pids: list[int]) -> None:
    """SIGKILL every one of ``pids`` still running, and remove the Fast DDS segments they
    leave."""
    running = [pid for pid in pids if alive(pid)]
    note_segments(running)
    for pid in running:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    gone_within(running, 2.0)
    remove_left(running)


def spawned_count() -> int:
    """How many processes `spawn` has started and `stop_spawned` not yet stopped."""
    return len(_spawned)


def stop_spawned(since: int = 0) -> None:
    """Stop every process group `spawn` started after the first ``since`` (and reap them)."""
    while len(_spawned) > since:
        proc = _spawned.pop()
        if proc.returncode is None:
            stop_group(proc)


def children_of(pid: int) -> list[int]:
    """The pids of the running children of process ``pid``."""
    return sorted(_running_with(1, pid))


def is_project_command(argv: list[str]) -> bool:
    """Whether a command line runs a node or tool of the project (or its code)."""
    return any('pendubot' in arg or Path(arg).name.removesuffix('.py') in PROJECT_EXECUTABLES
               for arg in argv)


def _ancestors(pid: int) -> set[int]:
    found = set()
    while pid > 1:
        found.add(pid)
        try:
            with open(f'/proc/{pid}/stat') as f:
                pid = int(f.read().rpartition(')')[2].split()[1])
        except (FileNotFoundError, ProcessLookupError):
            break
    return found


def leftover_processes(marker: str) -> dict[int, str]:
    """pid -> command line of every running process of the project whose environment has
    ``SESSION_ENV=marker``, but this process and its ancestors."""
    mine = _ancestors(os.getpid())
    want = f'{SESSION_ENV}={marker}'.encode()
    found = {}
    for proc in Path('/proc').glob('[0-9]*'):
        pid = int(proc.name)
        if pid in mine or not alive(pid):
            continue
        try:
            environ = (proc / 'environ').read_bytes().split(b'\0')
            argv = (proc / 'cmdline').read_bytes().decode(errors='replace').split('\0')[:-1]
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        if want in environ and is_project_command(argv):
            found[pid] = ' '.join(argv)
    return found


def mark_session() -> str:
    """Give this session (and every process it starts) its mark; returns it."""
    marker = os.environ.get(SESSION_ENV)
    if not marker or not marker.startswith(f'{os.getpid()}-'):
        marker = f'{os.getpid()}-{uuid.uuid4().hex[:12]}'
        os.environ[SESSION_ENV] = marker
    return marker


def pytest_configure(config: pytest.Config) -> None:
    mark_session()
    _segments_before.update(segment_names())


def segments_report() -> str:
    """Remove the Fast DDS segments that appeared during the session and that nobody holds
    (left by processes killed outside the kit's view); say how many there were before and
    are now."""
    new = sorted(segment_names() - _segments_before)
    removed = remove_orphaned(new)
    now = segment_names()
    held = len(now - _segments_before)
    return (f'fastrtps segments in /dev/shm: {len(_segments_before)} at the start, {len(now)} '
            f'at the end ({_killed_segments.removed} left by killed processes removed as '
            f'they were stopped, {len(removed)} more at the end; {held} new ones are held by '
            'processes still running)')


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Fail the session if a process of the project that it started is still running; say
    what it did to /dev/shm (`segments_report`)."""
    stop_spawned()
    marker = os.environ.get(SESSION_ENV, '')
    wait_until(lambda: not leftover_processes(marker), LEFTOVER_GRACE)
    left = leftover_processes(marker)
    reporter = session.config.pluginmanager.get_plugin('terminalreporter')
    report = segments_report()
    if reporter is not None:
        reporter.write('\n')  # after the progress of the last test
        reporter.write_line(report)
    if not left:
        return
    lines = [f'{len(left)} process(es) of the project outlived the test session:']
    lines += [f'  pid {pid}: {command}' for pid, command in sorted(left.items())]
    if reporter is not None:
        reporter.ensure_newline()
        for line in lines:
            reporter.write_line(line, red=True)
    else:
        print('\n'.join(lines), file=sys.stderr, flush=True)
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
