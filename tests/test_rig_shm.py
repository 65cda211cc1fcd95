"""Shared memory after a kill: a node killed with SIGKILL cannot remove its Fast DDS
segments; the starter removes them, before it restarts the node (--restart) or when it
stops, and leaves every other process's segments alone."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
import signal
import subprocess

import pytest

from pendubot_lab.rig.dds_segments import SHM, is_orphaned, owned_segments, segment_names

from testkit.processes import drain, stop_group
from testkit.rig import domain_id, node_pids, start
from testkit.waiting import read_until, wait_until

pytestmark = pytest.mark.graph

#: A segment of this test's own (held: it is alive), which no clean-up may touch.
BYSTANDER = 'fastrtps_c0ffee00c0ffee00'


@pytest.fixture
def bystander() -> object:
    """A segment in /dev/shm that this process holds while the test runs."""
    segment, lock = SHM / BYSTANDER, SHM / (BYSTANDER + '_el')
    segment.write_bytes(b'\0' * 64)
    lock.write_bytes(b'')
    fd = os.open(lock, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)
    yield BYSTANDER
    os.close(fd)
    for path in (segment, lock):
        path.unlink(missing_ok=True)


def held_by(pid: int) -> set[str]:
    """The segments ``pid`` holds once it has any (a node's participant is up)."""
    assert wait_until(lambda: owned_segments(pid), 30), f'pid {pid} holds no segment'
    return owned_segments(pid)


def start_rig(*options: str) -> tuple[subprocess.Popen, dict[str, int]]:
    starter = start('--clock', 'lockstep', '--quiet', '--domain-id', str(domain_id()),
                    *options)
    nodes = node_pids(read_until(starter, r'started ', 60))
    return starter, nodes


def test_a_killed_nodes_segments_are_gone_after_the_starter_is_done(bystander: str) -> None:
    starter, nodes = start_rig()
    try:
        pid = nodes['pendubot_observer']
        left = held_by(pid)
        wait_until(lambda: False, 1.5)  # the starter notes what its nodes hold every second
        os.kill(pid, signal.SIGKILL)
        lines = read_until(starter, r'^stopped', 60)
        assert starter.wait(30) == 1, lines
        assert any('node(s) died' in line for line in lines), lines
        assert f'removed {len(left)} shared-memory segment(s) of killed nodes' in lines[-1]
        assert left and not left & segment_names(), f'left by pid {pid}: {left}'
        assert Path(SHM / bystander).exists()
    finally:
        stop_group(starter)


def test_a_restarted_nodes_old_segments_are_gone_while_the_rig_runs_on(bystander: str
                                                                       ) -> None:
    starter, nodes = start_rig('--restart')
    try:
        pid = nodes['pendubot_sim']
        left = held_by(pid)
        wait_until(lambda: False, 1.5)
        os.kill(pid, signal.SIGKILL)
        lines = read_until(starter, r'restarted it', 60)
        assert any('pendubot_sim died' in line and 'shared-memory segment(s) it left' in line
                   for line in lines), lines
        # its participant's segment is gone; a port segment may be the new sim's now (it
        # listens on the same port), held, and so not left behind
        remaining = left & segment_names()
        assert left and all(not is_orphaned(name) for name in remaining), \
            f'left by pid {pid}: {sorted(remaining)}'
        assert any(not name.startswith('fastrtps_port') for name in left - remaining)
        assert Path(SHM / bystander).exists()
        assert starter.poll() is None
    finally:
        drain(starter)
        stop_group(starter)
