"""Shutdown: a signal to the starter and the recorder, as from the terminal they run in.

tests/test_starter.py covers the starter alone (every node gone within 5 s). Here the
starter and scripts/record.py share one process group, and the signal goes to the whole
group, as Ctrl-C (SIGINT) in their terminal or ``kill -TERM -<pgid>`` would send it: the
graph ends within 5 s leaving no process, and the recording is complete and readable.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from mcap.reader import make_reader
import pytest

from pendubot_lab.recording.reading import read_messages, sample_table

from testkit.processes import alive
from testkit.rig import RECORD_SCRIPT, SCRIPT, node_pids
from testkit.waiting import read_until

pytestmark = pytest.mark.graph


def messages_recorded(proc: subprocess.Popen, at_least: int, timeout: float) -> None:
    """Read the recorder's progress lines until it reports at_least messages."""
    def enough(line: str) -> bool:
        found = re.search(r'messages=(\d+)', line)
        return bool(found) and int(found.group(1)) >= at_least

    read_until(proc, enough, timeout)


def stop_all(procs: list[subprocess.Popen], pids: dict[str, int]) -> None:
    """Leave nothing behind: the starter gets SIGINT first so that it stops its nodes; what
    does not stop, its whole process group (the first process leads it) gets SIGKILL."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(procs[0].pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait()
    for pid in pids.values():
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_the_group_stops_everything_and_leaves_a_readable_recording(
        sig: signal.Signals, tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    procs: list[subprocess.Popen] = []
    pids: dict[str, int] = {}
    try:
        # One new process group (in this session) for both, as a shell makes for a job.
        starter = subprocess.Popen(
            [sys.executable, str(SCRIPT), '--clock', 'realtime', '--disturbance', '-1.6',
             '--quiet'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            process_group=0)
        procs.append(starter)
        recorder = subprocess.Popen(
            [sys.executable, str(RECORD_SCRIPT), '--output', str(path)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            process_group=starter.pid)
        procs.append(recorder)
        pids = node_pids(read_until(starter, r'started ', 30))
        messages_recorded(recorder, 8000, 90)
        t0 = time.monotonic()
        os.killpg(starter.pid, sig)
        out, _ = starter.communicate(timeout=10)
        stopped_in = time.monotonic() - t0
        assert stopped_in < 5.0, f'the graph took {stopped_in:.1f} s to stop'
        assert starter.returncode == 0, out
        assert not [n for n, pid in pids.items() if alive(pid)], 'a node outlived the starter'
        rec_out, _ = recorder.communicate(timeout=30)
        assert recorder.returncode == 0, rec_out
    finally:
        stop_all(procs, pids)
    # Complete: summary and footer written (the seeking reader needs them) ...
    with open(path, 'rb') as f:
        counts: dict[str, int] = {}
        for _schema, channel, _msg in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts.get('/true_state', 0) > 500 and counts.get('/diagnostics', 0) > 0, counts
    # ... and readable to the end, with its CSV next to it.
    cut: list[Exception] = []
    assert sum(1 for _ in read_messages(path, cut.append)) == sum(counts.values())
    assert not cut
    table = sample_table(path)
    assert len(table['t']) > 300
    assert path.with_suffix('.csv').exists()
    print(f'\n{sig.name} to the group: graph stopped in {stopped_in:.2f} s; recording of '
          f"{sum(counts.values())} messages, {len(table['t'])} complete samples")
