"""The rig as a user starts it: the scripts, the starter's output, the recorded topics, and
the ROS domain of this test session."""

from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess
import sys

from pendubot_lab.rig.isolation import claim_free_domain_id

from testkit.processes import spawn

REPO_ROOT = Path(__file__).resolve().parents[2]
#: ``scripts/start_graph.py``, the starter.
SCRIPT = REPO_ROOT / 'scripts' / 'start_graph.py'
#: ``scripts/record.py``, the recorder tool.
RECORD_SCRIPT = REPO_ROOT / 'scripts' / 'record.py'
#: [s] every process of a starter killed with SIGKILL is gone within this (its nodes, its live
#: view, a recorder it started).
ORPHAN_BUDGET = 2.0
#: Every topic a recording of the rig holds -> its message type.
TYPES = {
    '/encoders': 'sensor_msgs/msg/JointState',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/true_state': 'sensor_msgs/msg/JointState',
    '/motor_voltage': 'std_msgs/msg/Float64',
    '/controller_state': 'diagnostic_msgs/msg/DiagnosticStatus',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def domain_id() -> int:
    """The ROS domain of this session (conftest.py claims one), discovering on this machine
    only; outside a session, a free one claimed now."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    value = os.environ.get('ROS_DOMAIN_ID')
    return int(value) if value else claim_free_domain_id()


def start(*args: str) -> subprocess.Popen:
    """The starter with ``args``, in a process group of its own (stopped after the test if
    still there), its output (stdout and stderr) as text lines on ``stdout``."""
    return spawn([sys.executable, str(SCRIPT), *args], stdout=subprocess.PIPE,
                 stderr=subprocess.STDOUT, text=True, bufsize=1)


def node_pids(lines: list[str]) -> dict[str, int]:
    """node -> pid, from the starter's ``started ...`` line among ``lines``."""
    return {name: int(pid) for name, pid in re.findall(r'(pendubot_\w+) \(pid (\d+)\)',
                                                       ''.join(lines))}
