"""A balance law of a user's own: found by name, built per run, its parameters, its states
and its faults, in-process (docs/controllers.md)."""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

import numpy as np
import pytest

from pendubot_controller.law_api import LawSpecError, law_factory
from pendubot_controller.law_registry import LAW_GROUP, load_object, registered_names
from pendubot_controller.laws import MODES, ConditionalLaw, IntegralLaw, NoneLaw
from pendubot_controller.supervisor import BALANCE, SETTLE, Supervisor, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import lab_executor, map_runs

LAWS = Path(__file__).resolve().parent / 'laws' / 'user_laws.py'


def spec(name: str) -> str:
    return f'{LAWS}:{name}'


def run(law: str, duration: float = 6.0, **settings: object):
    return simulate(LoopConfig(duration=duration, supervisor=SupervisorSettings(
        integrator_mode=law, disturbance_voltage=-1.6, **settings)))


# ------------------------------------------------------------------------- the registry
def test_the_built_in_laws_are_registered_like_any_other():
    assert {'none', 'integral', 'conditional'} <= set(registered_names(LAW_GROUP))
    assert MODES == registered_names(LAW_GROUP)
    assert load_object('none') is NoneLaw and load_object('integral') is IntegralLaw
    assert load_object('pendubot_controller.laws:ConditionalLaw') is ConditionalLaw


def test_a_law_is_found_in_a_file_by_path():
    assert law_factory(spec('EtaLaw')).__name__ == 'EtaLaw'


@pytest.mark.parametrize('bad, reason', [
    ('pid', "unknown name 'pid'.*registered: .*conditional"),
    ('no_such_module_here:Law', 'does not import: ModuleNotFoundError'),
    ('pendubot_controller.laws:NoLaw', 'has no attribute'),
    ('/nowhere/law.py:Law', 'no such file'),
    ('pendubot_controller.laws:MODES', 'not a law class'),
])
def test_a_spec_that_names_no_law_is_refused_with_its_reason(bad, reason):
    with pytest.raises(LawSpecError, match=reason):
        SupervisorSettings(integrator_mode=bad)


def test_a_file_that_does_not_import_is_refused_with_the_error(tmp_path):
    broken = tmp_path / 'broken.py'
    broken.write_text('def law(:\n')
    with pytest.raises(LawSpecError, match='does not import: SyntaxError'):
        SupervisorSettings(integrator_mode=f'{broken}:law')


def test_a_law_that_does_not_construct_is_refused_when_chosen():
    with pytest.raises(LawSpecError, match='does not construct: RuntimeError: no gains'):
        Supervisor(SupervisorSettings(integrator_mode=spec('BrokenLaw')))
    sup = Supervisor()
    with pytest.raises(LawSpecError, match='does not construct'):
        sup.configure(integrator_mode=spec('BrokenLaw'))
    assert sup.settings.integrator_mode == 'conditional'


# ------------------------------------------------------------------ running a user's law
def test_a_users_law_balances_and_reports_its_state_by_name():
    traj = run(spec('EtaLaw'), duration=8.0)
    balance = traj.phase == 1
    assert traj.catch_time() is not None and traj.catch_time() < 5.0
    assert np.all(np.isnan(traj.sigma)) and np.all(np.isnan(traj.zeta))
    eta = traj.law_state['eta']
    assert np.all(np.isfinite(eta[balance])) and np.all(np.isnan(eta[~balance]))
    # the integral state holds the -1.6 V: the arm ends at its target
    assert abs(traj.x[-1, 0] - math.radians(75.0)) < math.radians(2.0)


def test_the_same_arithmetic_gives_the_built_in_laws_bits():
    eta, integral = run(spec('EtaLaw')), run('integral')
    np.testing.assert_array_equal(eta.x, integral.x)
    np.testing.assert_array_equal(eta.law_state['eta'], integral.zeta)
    assert eta.digest() != integral.digest()  # its state is named otherwise


def test_a_law_parameter_changes_the_run_and_is_checked_against_its_declaration():
    base = run(spec('EtaLaw'), duration=3.0)
    scaled = run(spec('EtaLaw'), duration=3.0, law_params=(('scale', 2.0),))
    assert np.max(np.abs(scaled.x - base.x)) > 1e-4
    with pytest.raises(ValueError, match=r'scale = 9.0 is outside the range \[0.0, 5.0\]'):
        SupervisorSettings(integrator_mode=spec('EtaLaw'), law_params=(('scale', 9.0),))
    with pytest.raises(ValueError, match=r"has no parameter\(s\) \['gain'\]"):
        SupervisorSettings(integrator_mode=spec('EtaLaw'), law_params=(('gain', 1.0),))


@pytest.mark.graph
def test_every_run_of_an_ensemble_gets_a_fresh_instance():
    config = LoopConfig(duration=4.0, supervisor=SupervisorSettings(
        integrator_mode=spec('CountingLaw'), disturbance_voltage=-1.6))
    with lab_executor(workers=2) as pool:  # in other processes, as an ensemble runs
        runs = map_runs(simulate, [config, config, replace(config, duration=4.0)], pool)
    for traj in runs:
        calls = traj.law_state['calls'][traj.phase == 1]
        assert calls[0] == 1.0  # counted from one at the catch, in every run
        np.testing.assert_array_equal(calls, np.arange(1, len(calls) + 1))
    np.testing.assert_array_equal(runs[0].law_state['calls'], runs[2].law_state['calls'])


@pytest.mark.parametrize('how', ['raise', 'nan', 'inf', 'text'])
def test_a_failing_law_gets_0_v_for_that_sample_and_the_arm_is_recovered(how):
    settings = SupervisorSettings(integrator_mode=spec('FailingLaw'), disturbance_voltage=-1.6,
                                  law_params=(('fail_at', 50), ('how', how)))
    sup = Supervisor(settings)
    traj = run(spec('FailingLaw'), duration=14.0, law_params=settings.law_params)
    first = np.flatnonzero(traj.phase == 1)[0]
    k = first + 49  # the 50th call
    assert traj.voltage[k] == 0.0 and traj.phase[k] == 2  # settle from there on
    assert traj.phase[k - 1] == 1
    # settled, swung up and caught again: a new instance, whose 50th call fails again
    assert np.count_nonzero(np.diff((traj.phase == 1).astype(int)) == 1) >= 2
    assert sup.law_faults == 0
    s2 = Supervisor(settings)
    for t, x in zip(traj.t[:k + 1], traj.xhat[:k + 1], strict=True):
        s2.update(t, x)
    assert s2.law_faults == 1 and s2.phase == SETTLE
    assert ('RuntimeError: the law gave up' if how == 'raise' else 'not a finite voltage') \
        in s2.last_law_fault


def test_switching_into_a_users_law_while_balancing_is_bumpless():
    traj_ref = run('conditional', duration=4.0)
    sup = Supervisor(SupervisorSettings(disturbance_voltage=-1.6))
    voltages = []
    for k, (t, x) in enumerate(zip(traj_ref.t, traj_ref.xhat, strict=True)):
        if k == 1500:
            assert sup.phase == BALANCE
            sup.configure(integrator_mode=spec('EtaLaw'))
        voltages.append(sup.update(t, x).voltage)
    assert abs(voltages[1500] - voltages[1499]) < 0.05
