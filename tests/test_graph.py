"""The real graph, three processes: swing-up and balance, start order, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import NODES, GraphOptions
from pendubot_msgs_py.names import CONTROLLER_NODE, SIM_NODE

from testkit.graph import GraphRun, upright_error, wait_balanced

pytestmark = pytest.mark.graph

THESIS_Q1 = math.radians(75.0)


def lockstep(mode: str = 'conditional', disturbance: float = -1.6, **kw: object) -> GraphOptions:
    return GraphOptions(clock='lockstep', mode=mode, disturbance=disturbance, **kw)


def in_process(duration: float, mode: str = 'conditional', disturbance: float = -1.6,
               mu: float = 0.25):
    return simulate(LoopConfig(duration=duration, supervisor=SupervisorSettings(
        integrator_mode=mode, disturbance_voltage=disturbance,
        law_params=law_params_of(mode, {'mu': mu}))))


@pytest.mark.parametrize('mode', ['none', 'integral', 'conditional'])
def test_lockstep_graph_swings_up_and_balances_in_every_mode(mode: str) -> None:
    with GraphRun(lockstep(mode)) as run:
        run.run_for(6.0, timeout=90)
        phases = [c['phase'] for c in run.controller]
        assert 'balance' in phases, f'never caught: phases {set(phases)}'
        catch = phases.index('balance')
        assert catch * 0.002 < 5.0, 'catch later than 5 s of simulated time'
        assert run.phase() == 'balance'
        assert all(c['mode'] == mode for c in run.controller)
        t, x = run.trajectory()
        last = x[t > 5.0]
        assert max(upright_error(s) for s in last) < 0.2, 'link 2 not held upright'


def test_lockstep_graph_equals_in_process_loop_and_repeats_exactly() -> None:
    runs = []
    for _ in range(2):
        with GraphRun(lockstep('conditional')) as run:
            run.run_for(3.0, timeout=60)
            runs.append(run.trajectory())
    ref = in_process(3.0)
    for t, x in runs:
        n = len(ref.t)
        assert len(t) >= n
        np.testing.assert_array_equal(t[:n], ref.t)
        assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9
    n = min(len(runs[0][0]), len(runs[1][0]))
    np.testing.assert_array_equal(runs[0][1][:n], runs[1][1][:n])


#: Rig effects for the graph-equals-in-process check (sim parameters = LoopConfig fields).
RIG = {'coulomb': (0.1, 0.005), 'static_friction': (0.15, 0.0), 'viscous': (0.02, 0.0),
       'th_scale': (1.05, 0.95, 1.02, 0.97, 1.03), 'amplifier_time_constant': 0.002,
       'delay_samples': 1, 'dac_bits': 12, 'torque_noise': 0.05, 'pulse_amplitude': 0.4,
       'pulse_width': 0.02, 'pulse_interval': 0.5, 'effects_seed': 5}


def test_lockstep_graph_with_rig_effects_equals_the_in_process_loop() -> None:
    with GraphRun(lockstep('integral', node_params={SIM_NODE: dict(RIG)})) as run:
        run.run_for(2.0, timeout=60)
        t, x = run.trajectory()
    ref = simulate(LoopConfig(duration=2.0, supervisor=SupervisorSettings(
        integrator_mode='integral', disturbance_voltage=-1.6)).with_changes(**RIG))
    n = len(ref.t)
    assert len(t) >= n
    np.testing.assert_array_equal(t[:n], ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9
    # The effects acted: the nominal loop goes elsewhere.
    assert np.max(np.abs(x[:n] - in_process(2.0, mode='integral').x)) > 1e-3


def test_lockstep_graph_with_the_energy_swing_up_equals_the_in_process_loop() -> None:
    # Controller parameters of the energy swing-up at another target, on a rig with
    # friction and delay and the disturbance in the swing-up: caught and the same bits.
    rig = {'coulomb': (0.15, 0.0), 'viscous': (0.02, 0.0), 'delay_samples': 1}
    controller = {'swing_up_method': 'energy', 'gain_source': 'model',
                  'target_q1': math.radians(110.0), 'disturbance_in_swing_up': True}
    opts = lockstep('integral', node_params={SIM_NODE: dict(rig),
                                             CONTROLLER_NODE: dict(controller)})
    with GraphRun(opts) as run:
        run.run_for(3.0, timeout=60)
        t, x = run.trajectory()
    ref = simulate(LoopConfig(duration=3.0, supervisor=SupervisorSettings(
        integrator_mode='integral', disturbance_voltage=-1.6, **controller)).with_changes(
        **rig))
    n = len(ref.t)
    assert ref.catch_time() is not None and ref.catch_time() < 3.0
    np.testing.assert_array_equal(t[:n], ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9


@pytest.mark.parametrize('order', [tuple(reversed(NODES)), (NODES[1], NODES[0], NODES[2])])
def test_start_order_does_not_matter_in_lockstep(order: tuple[str, ...]) -> None:
    with GraphRun(lockstep('integral'), order=order, start_delay=0.7) as run:
        run.run_for(2.0, timeout=60)
        t, x = run.trajectory()
    ref = in_process(2.0, mode='integral')
    n = len(ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9


def test_realtime_graph_swings_up_and_balances_started_in_any_order() -> None:
    # Raised priority, as a lab PC runs its loop: other jobs must not stall real time.
    opts = GraphOptions(clock='realtime', mode='conditional', disturbance=-1.6, nice=-10)
    with GraphRun(opts, order=tuple(reversed(NODES)), start_delay=0.3) as run:
        run.spin_until(lambda: run.phase() == 'balance', timeout=60, what='the catch')
        wait_balanced(run, 0, 3.0, 90)
        assert upright_error(run.states[-1][1]) < 0.2
