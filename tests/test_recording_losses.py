"""A real-time recorder never slows the loop and counts every message it loses.

The recorder tool is frozen (SIGSTOP) for longer than the loop topics' publishers keep
messages, as a recorder starved of CPU would be; it must take up again at once (its sample
time jumps past the freeze), and afterwards its summary line, the
recording's metadata, the CSV and its WARN diagnostic must all tell the same losses, and
the stamps that are missing must be exactly as many as it counted."""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
import yaml

from pendubot_lab.recording.reading import read_csv, read_messages
from pendubot_lab.recording.recorder import metadata_key
from pendubot_lab.rig.launcher import GraphOptions, GraphProcesses
from pendubot_msgs_py.diagnostics import status_values
from pendubot_msgs_py.wire import header_stamp_ns

from testkit.rig import REPO_ROOT, domain_id
from testkit.waiting import wait_until

pytestmark = [pytest.mark.graph, pytest.mark.slow]

STAMPED = ('encoders', 'joint_states', 'true_state')
#: [s] wall clock for the recorder to join the rig (its gate takes about 3.5 s once the
#: graph is discovered, which on a loaded machine takes seconds more).
JOIN_TIMEOUT = 60.0
#: [s] the recorder is frozen this long: 7500 samples at 500 Hz, more than three times what
#: the deepest publisher history keeps (RECORD_DEPTH, 2000).
FREEZE = 15.0
#: [s] wall clock for the recorder to take up again after the freeze (it prints its status
#: every 2 s; over UDP it took up within one status period in each of 4 runs).
RESUME_TIMEOUT = 20.0


def read_lines(proc: subprocess.Popen) -> tuple[list[str], threading.Thread]:
    """The lines ``proc`` prints, collected by a thread as they come."""
    lines: list[str] = []

    def collect() -> None:
        for line in proc.stdout:
            lines.append(line)

    thread = threading.Thread(target=collect, daemon=True)
    thread.start()
    return lines, thread


def recording(lines: list[str], after: float = 0.0) -> bool:
    """Whether the recorder's status lines show more than ``after`` s of recorded sample time
    (0: it has joined)."""
    return any(float(m.group(1)) > after for line in list(lines)
               if (m := re.match(r't=\s*([0-9.]+) s', line)))


def test_a_frozen_real_time_recorder_counts_what_it_lost(tmp_path: Path) -> None:
    bag = tmp_path / 'rt'
    graph = GraphProcesses(GraphOptions(namespace='rt', domain_id=domain_id()),
                           stdout=subprocess.DEVNULL)
    graph.start()
    try:
        recorder = subprocess.Popen(
            [sys.executable, str(REPO_ROOT / 'scripts' / 'record.py'), '--output', str(bag),
             '--namespace', '/rt'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, start_new_session=True)
        lines, reader = read_lines(recorder)
        # joined and recording every topic
        assert wait_until(lambda: recording(lines), JOIN_TIMEOUT), ''.join(lines)
        joined = time.monotonic()
        os.kill(recorder.pid, signal.SIGSTOP)
        time.sleep(FREEZE)  # more samples than the loop topics' publishers keep
        os.kill(recorder.pid, signal.SIGCONT)
        seen = len(lines)
        # it takes up again: its sample time has jumped past the freeze
        assert wait_until(lambda: recording(lines[seen:], after=FREEZE - 1.0),
                          RESUME_TIMEOUT), ''.join(lines)
        time.sleep(1.0)
        stopped = time.monotonic()
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=120)
        reader.join(timeout=10)
        out = ''.join(lines)
        assert not graph.dead(), graph.dead()
    finally:
        graph.stop()
    assert recorder.returncode == 0, out
    custom = yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    lost = {t: int(custom[metadata_key(t)]) for t in (*STAMPED, 'motor_voltage')}
    stamps: dict[str, list[int]] = {t: [] for t in STAMPED}
    warned = []
    for channel, _schema, msg in read_messages(bag):
        topic = channel.topic.rsplit('/', 1)[-1]
        if topic in stamps:
            stamps[topic].append(header_stamp_ns(msg.data))
        elif channel.topic == '/diagnostics':
            for status in deserialize_message(msg.data, DiagnosticArray).status:
                if status.name.endswith(': recording') and status.level == DiagnosticStatus.WARN:
                    warned.append(status_values(status, typed=True))
    # the loop did not wait for the frozen recorder: its sample time ran on meanwhile
    # (a real-time sample time follows the wall clock)
    span = (max(stamps['true_state']) - min(stamps['true_state'])) * 1e-9
    assert span > stopped - joined - 2.0, (span, stopped - joined)
    # which topics lose how much depends on how much DDS still holds after the freeze;
    # FREEZE s of 500 Hz is more than any history keeps, so some topic loses samples
    assert sum(lost.values()) > 500, lost
    summary = out.strip().splitlines()
    assert any(f'{t} {n}' in line for line in summary for t, n in lost.items()), out

    for topic, values in stamps.items():
        steps = np.diff(np.array(values))
        missing = int(np.sum(steps // int(np.median(steps)) - 1))
        if topic == 'joint_states':  # real time: the observer may skip a sample itself
            assert missing >= lost[topic]
        else:  # the sim publishes every sample
            assert missing == lost[topic], topic
    assert warned and any(v.get(f'lost_{t}', 0) > 0 for v in warned for t in lost if lost[t]), \
        warned

    table = read_csv(bag.with_suffix('.csv'))
    assert int(np.isnan(table['q1']).sum()) == lost['true_state']
