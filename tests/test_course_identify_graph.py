"""``lab rig --student ID --excite KIND --record DIR`` on the lockstep graph records what the
in-process excitation gives, bit for bit (docs/course/identify.md)."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from pendubot_lab.course.excitation import excite, read_recording, recording
from pendubot_lab.course.student_rig import DEMO_SECRET, student_rig

from testkit.processes import spawn, stop_group

pytestmark = pytest.mark.graph

LAB = Path(__file__).resolve().parents[1] / 'scripts' / 'lab.py'


def test_the_graph_excitation_recording_equals_the_in_process_one(tmp_path: Path) -> None:
    out = tmp_path / 'prbs'
    proc = spawn([sys.executable, str(LAB), 'rig', '--student', 'ada', '--excite', 'prbs',
                  '--clock', 'lockstep', '--duration', '3', '--record', str(out), '--quiet'],
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=180)
    finally:
        stop_group(proc)
    assert proc.returncode == 0, err[-2000:]
    graph = read_recording(out.with_suffix('.csv'))
    ref = recording(excite(student_rig('ada', DEMO_SECRET), 'prbs', 3.0))
    assert len(graph) >= len(ref)
    np.testing.assert_array_equal(graph[:len(ref)], ref)
