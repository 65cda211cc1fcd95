"""Run-time parameters of the real graph, through the standard parameter services."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pendubot_lab.rig.launcher import GraphOptions

from testkit.graph import GraphRun, upright_error

pytestmark = pytest.mark.graph

THESIS_Q1 = math.radians(75.0)


def test_mode_change_through_the_parameter_service_keeps_balance() -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6)
    with GraphRun(opts) as run:
        run.run_for(3.0, timeout=60)
        assert run.phase() == 'balance'
        results = run.set_parameters('pendubot_controller', integrator_mode='integral')
        assert results[0].successful, results[0].reason
        switched_at = run.sim_time()
        run.run_for(switched_at + 8.0, timeout=90)
        after = [c for c in run.controller if c['stamp_ns'] * 1e-9 > switched_at + 0.5]
        assert after and all(c['mode'] == 'integral' for c in after)
        assert all(c['phase'] == 'balance' for c in after), 'the switch dropped the arm'
        t, x = run.trajectory()
        late = x[t > t[-1] - 1.0]
        assert max(upright_error(s) for s in late) < 0.05
        # Integral action then removes the conditional law's remaining offset.
        assert abs(np.mean(late[:, 0]) - THESIS_Q1) < 0.01
        assert run.get_parameters('pendubot_controller', 'integrator_mode') == {
            'integrator_mode': 'integral'}


REFUSED = [
    ('pendubot_controller', 'integrator_mode', 'pid', "unknown name 'pid'"),
    ('pendubot_controller', 'law.gamma', 0.0, 'range'),
    ('pendubot_controller', 'mu', 0.0, 'range'),
    ('pendubot_controller', 'mu', -0.5, 'range'),
    ('pendubot_controller', 'mu', math.nan, ''),
    ('pendubot_controller', 'mu', 'wide', ''),
    ('pendubot_controller', 'law.mu', 0.0, 'range'),
    ('pendubot_controller', 'disturbance_voltage', math.inf, ''),
    ('pendubot_controller', 'gain_source', 'guess', 'not one of'),
    ('pendubot_sim', 'clock_mode', 'realtime', 'read-only'),
    ('pendubot_sim', 'voltage_limit', -1.0, 'range'),
    ('pendubot_observer', 'epsilon', 0.0, 'range'),
]


def test_refused_values_come_back_unsuccessful_and_change_nothing() -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6)
    with GraphRun(opts) as run:
        run.run_for(2.0, timeout=60)
        for node, name, value, reason in REFUSED:
            before = run.get_parameters(node, name)
            result = run.set_parameters(node, **{name: value})[0]
            assert not result.successful, f'{node} accepted {name} = {value!r}'
            assert result.reason, f'{node} refused {name} = {value!r} without a reason'
            assert reason.lower() in result.reason.lower(), result.reason
            assert run.get_parameters(node, name) == before
        # An atomic batch with one refused value changes none of them.
        result = run.set_parameters_atomically('pendubot_controller', mu=0.15,
                                               integrator_mode='pid')
        assert not result.successful and 'pid' in result.reason
        assert run.get_parameters('pendubot_controller', 'mu', 'integrator_mode') == {
            'mu': 0.25, 'integrator_mode': 'conditional'}
        run.run_for(run.sim_time() + 2.0, timeout=60)
        assert run.phase() == 'balance'
        assert all(c['mode'] == 'conditional' for c in run.controller)


def test_mu_and_law_mu_are_one_parameter() -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6, mu=0.2)
    with GraphRun(opts) as run:
        run.run_for(1.5, timeout=60)
        both = ('mu', 'law.mu')
        assert run.get_parameters('pendubot_controller', *both) == {'mu': 0.2, 'law.mu': 0.2}
        assert run.set_parameters('pendubot_controller', mu=0.15)[0].successful
        assert run.get_parameters('pendubot_controller', *both) == {'mu': 0.15, 'law.mu': 0.15}
        assert run.set_parameters('pendubot_controller', **{'law.mu': 0.3})[0].successful
        assert run.get_parameters('pendubot_controller', *both) == {'mu': 0.3, 'law.mu': 0.3}
        result = run.set_parameters_atomically('pendubot_controller', mu=0.1,
                                               **{'law.mu': 0.4})
        assert not result.successful and 'another name of law.mu' in result.reason
        assert run.get_parameters('pendubot_controller', *both) == {'mu': 0.3, 'law.mu': 0.3}


@pytest.mark.parametrize('name, value', [('mu', 0.15), ('disturbance_voltage', -1.0),
                                         ('swing_up_kp', 40.0)])
def test_accepted_values_take_effect(name: str, value: float) -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', disturbance=-1.6)
    with GraphRun(opts) as run:
        run.run_for(1.5, timeout=60)
        assert run.set_parameters('pendubot_controller', **{name: value})[0].successful
        assert run.get_parameters('pendubot_controller', name) == {name: value}
        if name == 'disturbance_voltage':
            run.run_for(run.sim_time() + 0.2, timeout=30)
            assert run.controller[-1]['disturbance'] == value
