"""--plant / --controller NAME=VALUE settings reach the in-process run and the graph."""

from __future__ import annotations

import math

import pytest

from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_lab.loop.overrides import Overrides
from pendubot_lab.rig.launcher import node_commands
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_msgs_py.names import CONTROLLER_NODE, SIM_NODE
from pendubot_sim.effects import PlantEffects


def test_plant_and_controller_settings_reach_the_loop_config():
    ov = Overrides.parse(
        ['coulomb=0.15,0', 'viscous=0.02,0', 'th_scale=1.1,0.9,1,1,1.05', 'delay_samples=1',
         'voltage_limit=8', 'hidden_torque=-0.2'],
        ['target_q1=1.9199', 'gain_source=model', 'disturbance_in_swing_up=true'])
    case = ov.on_case(THESIS_CASES[2])
    config = case.loop_config(2.0)
    params, effects = config.true_rig()
    assert params.coulomb == (0.15, 0.0) and params.viscous == (0.02, 0.0)
    assert params.th1 == pytest.approx(0.0308 * 1.1) and params.voltage_limit == 8.0
    assert effects == PlantEffects(delay_samples=1)
    assert config.hidden_torque == -0.2
    s = config.supervisor
    assert (s.target_q1, s.gain_source, s.disturbance_in_swing_up) == (1.9199, 'model', True)
    assert (s.integrator_mode, s.disturbance_voltage) == ('integral', -1.6)  # the case's
    assert case.target() == pytest.approx((1.9199, math.pi / 2 - 1.9199))


def test_the_same_settings_become_the_graph_nodes_parameters():
    ov = Overrides.parse(['coulomb=0.15,0', 'delay_samples=1'],
                         ['integrator_mode=none', 'target_q1=1.2'])
    commands = node_commands(ov.on_case(THESIS_CASES[3]).graph_options(None))
    sim, ctl = ' '.join(commands[SIM_NODE]), ' '.join(commands[CONTROLLER_NODE])
    assert 'coulomb:=[0.15,0.0]' in sim and 'delay_samples:=1' in sim
    assert 'integrator_mode:=none' in ctl and 'target_q1:=1.2' in ctl
    assert 'integrator_mode:=conditional' not in ctl


@pytest.mark.parametrize('plant, controller, match', [
    (['colomb=0.1,0'], [], 'unknown plant setting'),
    (['coulomb=0.1'], [], 'expected 2'),
    (['coulomb=-0.1,0'], [], 'non-negative'),
    (['delay_samples=one'], [], 'delay_samples'),
    (['th_scale=0.1,0.1,3,1,1'], [], 'positive definite'),
    ([], ['integrator_mode=pid'], "unknown name 'pid'"),
    ([], ['disturbance_in_swing_up=maybe'], 'true or false'),
    ([], ['target_q1'], 'NAME=VALUE'),
])
def test_bad_settings_are_refused_with_the_reason(plant, controller, match):
    with pytest.raises(ValueError, match=match):
        Overrides.parse(plant, controller)


def test_no_settings_change_nothing():
    config = LoopConfig()
    assert Overrides.parse().loop_config(config) is config


@pytest.mark.parametrize('name', ['law.mu', 'mu'])
def test_a_law_parameter_reaches_the_law_that_declares_it(name):
    # mu is law.mu by the interface's name; the integral law declares neither.
    ov = Overrides.parse([], [f'{name}=0.15', 'law.gamma=2'])
    conditional, integral = (ov.on_case(c) for c in THESIS_CASES[3:1:-1])
    assert conditional.settings().law_values() == {'mu': 0.15, 'gamma': 2.0}
    assert (integral.settings().integrator_mode, integral.settings().law_params) == (
        'integral', ())
    ctl = ' '.join(node_commands(conditional.graph_options(None))[CONTROLLER_NODE])
    assert 'law.mu:=0.15' in ctl and 'law.gamma:=2.0' in ctl
    switched = Overrides.parse([], [f'{name}=0.15', 'integrator_mode=none'])
    assert switched.on_case(THESIS_CASES[3]).settings().law_params == ()
    with pytest.raises(ValueError, match='unknown controller setting'):
        Overrides.parse([], ['law.mux=0.15'])
