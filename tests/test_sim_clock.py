"""The sim refuses use_sim_time: it is the source of simulated time and would freeze."""

from __future__ import annotations

import subprocess

import pytest
from rclpy.parameter import Parameter

from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_lab.rig.launcher import executable
from pendubot_sim.sim_node import PendubotSim, SimTimeError

from testkit.inprocess import rclpy_context

pytestmark = pytest.mark.graph


def test_sim_node_refuses_use_sim_time_in_process() -> None:
    with rclpy_context() as ctx:
        with pytest.raises(SimTimeError, match='use_sim_time:=true is refused'):
            PendubotSim(context=ctx, start_parameter_services=False,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
        sim = PendubotSim(context=ctx, start_parameter_services=False)  # without: fine
        sim.destroy_node()


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_sim_process_exits_with_a_clear_error_instead_of_freezing(mode: str) -> None:
    proc = subprocess.run(
        [executable('pendubot_sim', 'pendubot_sim'), '--ros-args', '-p', 'use_sim_time:=true',
         '-p', f'clock_mode:={mode}'], env=localhost_only_env(None), capture_output=True,
        text=True, timeout=60)
    assert proc.returncode == 2
    assert 'use_sim_time:=true is refused' in proc.stderr
    assert 'clock_mode:=lockstep' in proc.stderr
    assert 'Traceback' not in proc.stderr
