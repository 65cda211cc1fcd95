"""The law ``sac_balance`` on the lockstep graph: 60 s under the thesis disturbance, balanced,
and the recorded run equal to its in-process twin."""

from __future__ import annotations

import numpy as np
import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE

from testkit.graph import GraphRun, upright_error

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_sac_balance_balances_60_s_on_the_graph_as_in_process() -> None:
    opts = GraphOptions(clock='lockstep', mode='sac_balance', disturbance=THESIS_DISTURBANCE)
    with GraphRun(opts) as run:
        run.run_for(60.0, timeout=600)
        t, x = run.trajectory()
    phases = [c['phase'] for c in run.controller]
    first = phases.index('balance')
    assert set(phases[first:]) == {'balance'}, 'it fell'
    assert upright_error(x[-1]) < 0.2
    ref = simulate(LoopConfig(duration=60.0, supervisor=SupervisorSettings(
        integrator_mode='sac_balance', disturbance_voltage=THESIS_DISTURBANCE)))
    n = len(ref.t)
    assert len(t) >= n
    np.testing.assert_array_equal(t[:n], ref.t)
    np.testing.assert_array_equal(x[:n], ref.x)
