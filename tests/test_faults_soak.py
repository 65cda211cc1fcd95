"""A short soak: scripts/soak.py for 45 s of real-time balance with parameter changes.

The long run (10 min) is in docs/faults.md; this one checks the script and that nothing
grows or drifts within a generous bound: the arm stays up (or is lost only while the
machine holds the rig up, and caught again), no node's memory grows by more than 20 MB,
the late-sample share stays below a half.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.slow]

SOAK = Path(__file__).resolve().parents[1] / 'scripts' / 'soak.py'


def test_short_soak_keeps_the_arm_up_with_steady_memory(tmp_path: Path) -> None:
    report, plot = tmp_path / 'soak.json', tmp_path / 'soak.png'
    proc = subprocess.run(
        [sys.executable, str(SOAK), '--minutes', '0.75', '--interval', '3',
         '--change-every', '2', '--json', str(report), '--plot', str(plot)],
        capture_output=True, text=True, timeout=300)
    print(proc.stdout[-1500:])
    assert proc.returncode in (0, 1), proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads(report.read_text())['summary']
    assert plot.stat().st_size > 10_000
    assert summary['nodes_ran_throughout']
    assert summary['duration_s'] >= 44.0
    # Arm up: balancing in most samples, and every loss of balance explained by the rig
    # being held up at the time (on a shared machine another job can take the CPU for
    # longer than the watchdogs allow, even at a raised priority; the supervisor then
    # catches the arm again).
    assert summary['balance_share'] >= 0.6, summary
    assert summary['unexplained_losses'] == 0, summary['losses']
    for node, m in summary['memory'].items():
        assert m['growth_mb'] < 20.0, f'{node} grew by {m["growth_mb"]:.1f} MB'
    assert summary['late_share_overall'] < 0.5
    changes = summary['parameter_changes']
    assert changes['ok'] >= 15 and changes['refused'] == 0
