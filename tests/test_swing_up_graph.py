"""A swing-up of one's own in a file, named by its spec, runs on the lockstep graph as it
runs in-process, and a broken one is refused live, changing nothing
(docs/swing-up.md#your-own-swing-up)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_msgs_py.names import CONTROLLER_NODE

from testkit.graph import GraphRun

pytestmark = pytest.mark.graph

FILE = Path(__file__).resolve().parent / 'laws' / 'user_swing_ups.py'
THROW = f'{FILE}:Throw'


def test_a_file_swing_up_on_the_lockstep_graph_equals_the_in_process_loop() -> None:
    opts = GraphOptions(clock='lockstep', node_params={CONTROLLER_NODE: {
        'swing_up_method': THROW}})
    with GraphRun(opts) as run:
        run.run_for(2.0, timeout=90)
        t, x = run.trajectory()
        phases = [c['phase'] for c in run.controller]
        assert run.get_parameters(CONTROLLER_NODE, 'swing_up_method') == {
            'swing_up_method': THROW}
        refused = run.set_parameters(CONTROLLER_NODE,
                                     swing_up_method=f'{FILE}:NotASwingUp')[0]
        assert not refused.successful and 'not a subclass' in refused.reason
        assert run.get_parameters(CONTROLLER_NODE, 'swing_up_method') == {
            'swing_up_method': THROW}
    ref = simulate(LoopConfig(duration=2.0, supervisor=SupervisorSettings(
        swing_up_method=THROW)))
    n = len(ref.t)
    assert len(t) >= n
    np.testing.assert_array_equal(t[:n], ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9
    assert ref.catch_time() is not None and ref.catch_time() < 1.0
    assert 'swing_up' in phases and 'balance' in phases
