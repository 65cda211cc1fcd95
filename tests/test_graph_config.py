"""One source for a run's configuration: the nodes' defaults, LoopConfig and the graph agree."""

from __future__ import annotations

from dataclasses import fields
import math

import pytest

from pendubot_controller import controller_node
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_lab.loop.graph_config import node_parameters
from pendubot_lab.rig.launcher import GraphOptions, node_commands
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_model.model import NOMINAL
from pendubot_model.run_defaults import SAMPLE_RATE_RANGE_HZ, sample_period_ns
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE
from pendubot_observer import observer_node
from pendubot_sim import sim_node
from pendubot_sim.effects import RigSettings

SPECS = {SIM_NODE: {s.name: s for s in sim_node.PARAMETERS},
         OBSERVER_NODE: {s.name: s for s in observer_node.PARAMETERS},
         CONTROLLER_NODE: {s.name: s for s in controller_node.PARAMETERS}}

#: A run that changes every field the graph can run from its default.
CHANGED = LoopConfig(
    rate_hz=1000.0, counts_per_rev=5000, epsilon=0.004, hidden_torque=-0.2,
    x0=(-1.5, 0.0, 0.1, 0.0), encoder_zero_offset=(0.001, -0.002),
    plant=NOMINAL.with_changes(voltage_limit=8.0), rig=RigSettings(
        viscous=(0.02, 0.01), coulomb=(0.15, 0.0), static_friction=(0.2, 0.0),
        th_scale=(1.1, 0.9, 1.0, 1.0, 1.05), amplifier_time_constant=0.002, delay_samples=1,
        dac_bits=12, torque_noise=0.05, pulse_amplitude=1.0, pulse_width=0.1,
        pulse_interval=3.0, effects_seed=7),
    supervisor=SupervisorSettings(integrator_mode='integral',
                                  disturbance_voltage=-1.6, target_q1=1.2,
                                  gain_source='model', swing_up_method='energy'))


def test_the_nodes_defaults_are_the_in_process_loops_defaults() -> None:
    for node, params in node_parameters(LoopConfig()).items():
        for name, value in params.items():
            assert SPECS[node][name].default == value, f'{node}.{name}'


def test_every_field_of_a_run_reaches_a_node_parameter_of_the_right_type() -> None:
    params = node_parameters(CHANGED)
    defaults = node_parameters(LoopConfig())
    for node in params:
        for name, value in params[node].items():
            SPECS[node][name].check(value)  # accepted by the node as it is
    changed = {(n, k) for n in params for k in params[n] if params[n][k] != defaults[n][k]}
    # every LoopConfig field but the duration, every rig setting, and every supervisor
    # setting changed above; the rate reaches the sim and the controller
    assert len(changed) == len([f for f in fields(LoopConfig)
                                if f.name not in ('duration', 'supervisor', 'plant', 'x0',
                                                  'encoder_zero_offset', 'controller', 'rig')]
               ) + len(fields(RigSettings)) + 1 + 2 + 2 + 5 + 1
    assert {f.name for f in fields(SupervisorSettings)} - {'law_params'} | {'rate_hz'} == \
        set(params[CONTROLLER_NODE])


def test_a_laws_own_parameters_reach_the_controller_as_law_parameters() -> None:
    config = LoopConfig(supervisor=SupervisorSettings(law_params=(('mu', 0.15),
                                                                  ('gamma', 2.5))))
    params = node_parameters(config)[CONTROLLER_NODE]
    assert params['law.mu'] == 0.15 and params['law.gamma'] == 2.5
    assert 'law_params' not in params and 'mu' not in params
    assert controller_node.settings_from(params) == config.supervisor


@pytest.mark.parametrize('change, match', [
    ({'counts_per_rev': None}, 'exact angles'),
    ({'epsilon': None}, 'ideal velocities'),
    ({'x0': (-1.5, 0.3, 0.0, 0.0)}, 'at rest'),
    ({'plant': NOMINAL.with_changes(th1=0.04)}, 'th_scale'),
])
def test_what_only_the_in_process_loop_can_do_is_refused(change, match) -> None:
    with pytest.raises(ValueError, match=match):
        node_parameters(LoopConfig().with_changes(**change))


def test_an_experiment_case_starts_its_nodes_with_its_loop_config() -> None:
    case = THESIS_CASES[4]
    commands = node_commands(case.graph_options(None))
    config = case.loop_config(1.0)
    sim, ctl = ' '.join(commands[SIM_NODE]), ' '.join(commands[CONTROLLER_NODE])
    assert f'initial_q1:={config.x0[0]!r}' in sim and 'rate_hz:=500.0' in sim
    assert 'mu:=0.15' in ctl and 'disturbance_voltage:=-1.6' in ctl
    assert 'integrator_mode:=conditional' in ctl
    assert f'epsilon:={config.epsilon!r}' in ' '.join(commands[OBSERVER_NODE])


def test_one_sample_period_for_the_sim_node_and_the_in_process_loop() -> None:
    spec = SPECS[SIM_NODE]['rate_hz']
    assert spec.float_range == SAMPLE_RATE_RANGE_HZ
    assert GraphOptions().rate == LoopConfig().rate_hz == spec.default
    low, high = SAMPLE_RATE_RANGE_HZ
    assert sample_period_ns(low) == round(1e9 / low)
    assert sample_period_ns(high) == round(1e9 / high)
    for rate in (math.nextafter(low, 0.0), math.nextafter(high, math.inf)):
        with pytest.raises(ValueError):
            spec.check(rate)
        with pytest.raises(ValueError):
            sample_period_ns(rate)
