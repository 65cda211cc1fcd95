"""The swing-up/balance supervisor: phases, disturbance, settings, falls and mode changes."""

import math

import numpy as np
import pytest

from pendubot_controller.laws import ConditionalLaw, IntegralLaw
from pendubot_controller.supervisor import Supervisor, SupervisorSettings
from pendubot_controller.swing_up.pfl import SwingUpGains, pfl_voltage
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import perturbed
from pendubot_model.model import upright_equilibrium

from testkit.core import (
    BALANCE,
    SWING_UP,
    TARGET_Q1,
    lab_run,
    moving_mean,
    phase_changes,
)

DT = 0.002
UPRIGHT = upright_equilibrium(TARGET_Q1).x
HANGING = np.array([-math.pi / 2, 0.0, 0.0, 0.0])
TARGET_60 = math.radians(60.0)


def balancing(mode='conditional', samples=50, **settings):
    """A supervisor that caught the arm and balanced it for `samples` samples."""
    sup = Supervisor(SupervisorSettings(integrator_mode=mode, disturbance_voltage=-1.6,
                                        **settings))
    x = UPRIGHT + np.array([0.01, 0.0, -0.008, 0.0])
    for k in range(samples):
        sup.update(k * DT, x)
    assert sup.phase == 'balance'
    return sup, samples * DT, x


def snapshot(sup):
    law = sup.law
    state = (np.array(law.integrator.sigma).copy(), law.integrator.mu) \
        if isinstance(law, ConditionalLaw) else getattr(law, 'zeta', None)
    return {'settings': sup.settings, 'gains': sup.gains, 'law': law, 'law_state': state,
            'phase': sup.phase, 'last_u_law': sup.last_u_law, 'last_t': sup._last_t,
            'catches': sup.catches, 'falls': sup.falls}


def assert_unchanged(sup, before):
    after = snapshot(sup)
    assert after['settings'] is before['settings']
    assert after['gains'] is before['gains']
    assert after['law'] is before['law']
    for key in ('phase', 'last_u_law', 'last_t', 'catches', 'falls'):
        assert after[key] == before[key], key
    if isinstance(before['law_state'], tuple):
        np.testing.assert_array_equal(after['law_state'][0], before['law_state'][0])
        assert after['law_state'][1] == before['law_state'][1]
    else:
        assert after['law_state'] == before['law_state']


# ----------------------------------------------------------------------------- phases
def test_first_sample_decides_where_to_begin():
    assert Supervisor().phase is None
    assert Supervisor().update(0.0, HANGING).phase == 'swing_up'
    assert Supervisor().update(0.0, UPRIGHT).phase == 'balance'  # caught at once
    moving = HANGING + np.array([0.6, 2.0, -0.4, 1.0])  # e.g. a controller restarted
    assert Supervisor().update(0.0, moving).phase == 'settle'


def test_swing_up_uses_partial_feedback_linearisation_without_the_disturbance():
    sup = Supervisor(SupervisorSettings(disturbance_voltage=-1.6))
    command = sup.update(0.0, HANGING)
    assert command.phase == 'swing_up' and command.disturbance == 0.0
    assert command.voltage == pfl_voltage(HANGING, TARGET_Q1, SwingUpGains(60.0, 9.0))
    assert math.isnan(command.sigma) and math.isnan(command.zeta)


def test_disturbance_can_be_added_during_the_swing_up_too():
    sup = Supervisor(SupervisorSettings(disturbance_voltage=-1.6,
                                        disturbance_in_swing_up=True))
    command = sup.update(0.0, HANGING)
    assert command.disturbance == -1.6
    assert command.voltage == pytest.approx(command.u_law - 1.6)


def test_catch_window_switches_to_balance_and_adds_the_disturbance():
    sup = Supervisor(SupervisorSettings(integrator_mode='integral', disturbance_voltage=-1.6))
    assert sup.update(0.0, HANGING).phase == 'swing_up'
    outside = UPRIGHT + np.array([0.35, 0.0, -0.35, 0.0])  # q1 off by more than 0.3 rad
    assert sup.update(DT, outside).phase == 'swing_up'
    e = np.array([0.25, 0.0, -0.2, 0.0])
    command = sup.update(2 * DT, UPRIGHT + e)
    assert command.phase == 'balance' and sup.catches == 1
    assert isinstance(sup.law, IntegralLaw)
    assert command.disturbance == -1.6
    assert command.voltage == pytest.approx(command.u_law - 1.6)
    # A fresh integral law: zeta = 0 for this output, then one sample of e1 integrated.
    assert command.u_law == pytest.approx(sup.gains.u_e - sup.gains.K_a[:4] @ e)
    assert command.zeta == pytest.approx(DT * e[0]) and math.isnan(command.sigma)


def test_a_fall_is_detected_and_the_arm_is_settled_before_swinging_up_again():
    sup, t, _ = balancing()
    fallen = UPRIGHT + np.array([0.0, 0.0, 0.9, 0.0])  # link 2 0.9 rad from upright
    assert sup.update(t, fallen).phase == 'settle'
    assert sup.falls == 1
    # Settling: link 1 is driven to hanging; the swing-up waits for 1 s of stillness.
    command = sup.update(t + DT, HANGING + np.array([0.05, 0.0, 0.0, 0.0]))
    assert command.phase == 'settle' and command.voltage < 0.0
    k0 = round((t + DT) / DT) + 1
    phases = [sup.update(k * DT, HANGING).phase for k in range(k0, k0 + 600)]
    first_swing = phases.index('swing_up')
    assert first_swing * DT == pytest.approx(1.0, abs=2 * DT)
    assert set(phases[:first_swing]) == {'settle'}


def test_a_moving_arm_does_not_count_as_settled():
    sup, t, _ = balancing()
    sup.update(t, UPRIGHT + np.array([0.0, 0.0, 1.0, 0.0]))
    k0 = round(t / DT) + 1

    def swinging(k):  # link 2 still swinging by 0.1 rad, at 1 Hz
        phase = math.tau * (k - k0) * DT
        return HANGING + np.array([0.0, 0.0, 0.1 * math.sin(phase), 0.1 * math.tau
                                   * math.cos(phase)])
    assert {sup.update(k * DT, swinging(k)).phase for k in range(k0, k0 + 1000)} == {'settle'}


def test_an_arm_at_rest_off_hanging_with_biased_rates_counts_as_settled():
    # A constant torque the observer does not know of: the estimated rates of an arm at
    # rest are not zero (0.4-1.2 rad/s at 1 V), and the rest is judged from the angles.
    sup, t, _ = balancing()
    sup.update(t, UPRIGHT + np.array([0.0, 0.0, 1.0, 0.0]))
    at_rest = HANGING + np.array([0.02, 0.65, -0.02, -1.16])
    k0 = round(t / DT) + 1
    phases = [sup.update(k * DT, at_rest).phase for k in range(k0, k0 + 600)]
    assert phases.index('swing_up') * DT == pytest.approx(1.0, abs=2 * DT)


def test_lost_estimates_drop_the_balance():
    sup, t, x = balancing()
    sup.notify_estimates_lost()
    assert sup.phase == 'settle'
    assert sup.update(t, x).phase == 'settle'


@pytest.mark.parametrize('x', [
    [math.nan, 0.0, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0], [0.0, 0.0, 0.0, -math.inf],
    [1.3, 0.0, 0.26], [1.3, 0.0, 0.26, 0.0, 0.0],
])
def test_non_finite_or_malformed_estimate_is_refused_and_changes_nothing(x):
    sup, t, _ = balancing()
    before = snapshot(sup)
    with pytest.raises(ValueError):
        sup.update(t, np.array(x))
    assert_unchanged(sup, before)


def test_non_finite_time_is_refused_and_changes_nothing():
    sup, _, x = balancing()
    before = snapshot(sup)
    with pytest.raises(ValueError):
        sup.update(math.nan, x)
    assert_unchanged(sup, before)


# --------------------------------------------------------------------------- settings
BAD_CHANGES = [
    {'integrator_mode': 'pid'},
    {'integrator_mode': None},
    {'law_params': (('mu', 0.0),)},
    {'law_params': (('mu', -0.25),)},
    {'law_params': (('mu', math.nan),)},
    {'law_params': (('mu', math.inf),)},
    {'law_params': (('mu', 0.15), ('mu', 0.2))},
    {'mu': 0.15},  # the conditional law's parameter, not a supervisor setting
    {'target_q1': TARGET_60},  # the thesis's gains exist only at 75 deg
    {'gain_source': 'factory'},
    {'gain_source': 'model', 'target_q1': 0.0},  # uncontrollable there
    {'gain_source': 'model', 'target_q1': math.nan},
    {'disturbance_voltage': math.nan},
    {'catch_window': 0.0},
    {'fall_angle': -0.8},
    {'settle_time': 0.0},
    {'swing_up_kp': 0.0},
    {'swing_up_kd': math.inf},
    {'kp': 60.0},
    {'integrator_mode': 'conditional', 'law_params': (('mu', -1.0),)},  # good with bad
    {'integrator_mode': 'none', 'gain_source': 'thesis', 'target_q1': TARGET_60},
]


@pytest.mark.parametrize('changes', BAD_CHANGES, ids=[str(c) for c in BAD_CHANGES])
@pytest.mark.parametrize('mode', ['none', 'integral', 'conditional'])
def test_configure_refuses_bad_values_and_changes_nothing(mode, changes):
    sup, t, x = balancing(mode)
    before = snapshot(sup)
    settings = before['settings']
    with pytest.raises(ValueError):
        sup.configure(**changes)
    assert_unchanged(sup, before)
    assert sup.settings == settings
    # And the supervisor carries on as before.
    reference, _, _ = balancing(mode)
    assert sup.update(t, x) == reference.update(t, x)


def test_configure_mu_gives_the_running_conditional_law_its_new_mu():
    sup, t, x = balancing('conditional')
    law, last = sup.law, sup.last_u_law
    sup.configure(law_params=(('mu', 0.15),))
    assert sup.settings.law_values() == {'mu': 0.15, 'gamma': 1.0}
    assert isinstance(sup.law, ConditionalLaw) and sup.law.integrator.mu == 0.15
    assert law.integrator.mu == 0.25, 'the running law was changed, not a copy of it'
    assert sup.update(t, x).u_law == pytest.approx(last, abs=1e-12)


def test_a_prepared_change_changes_nothing_until_it_is_committed():
    sup, t, x = balancing('conditional')
    before = snapshot(sup)
    with pytest.raises(ValueError):
        sup.prepare(integrator_mode='pid')
    job = sup.prepare(integrator_mode='integral', law_params=())
    change = job()  # the work, e.g. on another thread
    assert_unchanged(sup, before)
    sup.update(t + DT, x)  # the loop goes on meanwhile
    sup.commit(change)
    assert isinstance(sup.law, IntegralLaw) and sup.settings.integrator_mode == 'integral'
    with pytest.raises(ValueError, match='changed since'):
        sup.commit(change)  # prepared from settings no longer in force


def test_a_law_that_refuses_its_new_parameters_in_the_job_changes_nothing():
    sup, _, _ = balancing('conditional')

    def refuse(**values):
        raise ValueError('no such design')
    sup.law.set_parameters = refuse  # the job's copy of the running law refuses too
    before = snapshot(sup)
    job = sup.prepare(law_params=(('mu', 0.15),))
    with pytest.raises(ValueError, match='no such design'):
        job()
    assert_unchanged(sup, before)


def test_configure_mode_while_balancing_continues_from_the_last_output():
    sup, t, x = balancing('none')
    last = sup.last_u_law
    sup.configure(integrator_mode='integral')
    assert isinstance(sup.law, IntegralLaw)
    assert sup.update(t, x).u_law == pytest.approx(last, abs=1e-12)


def test_configure_disturbance_applies_from_the_next_sample():
    sup, t, x = balancing('integral')
    sup.configure(disturbance_voltage=0.4)
    command = sup.update(t, x)
    assert command.disturbance == 0.4
    assert command.voltage == pytest.approx(command.u_law + 0.4)


def test_settings_refuse_bad_values_at_construction():
    for changes in BAD_CHANGES:
        if 'kp' in changes or 'mu' in changes:  # no such fields: a TypeError here
            continue
        with pytest.raises(ValueError):
            Supervisor(SupervisorSettings(**changes))


# ---------------------------------------------------------------- closed-loop recovery
@pytest.fixture(scope='module')
def fall_and_recovery():
    """Balance started from a bad state: link 2 0.25 rad off upright and falling at 6 rad/s.

    Frictionless plant, 1250 counts, observer, conditional mu = 0.25, d = -1.6 V."""
    x0 = (TARGET_Q1, 0.0, math.radians(15.0) + 0.25, 6.0)
    seen = []

    def keep(k, supervisor):
        if k == 0:
            seen.append(supervisor)

    settings = SupervisorSettings(integrator_mode='conditional', disturbance_voltage=-1.6)
    trajectory = simulate(LoopConfig(duration=35.0, supervisor=settings, x0=x0),
                          on_sample=keep)
    return trajectory, seen[0]


ALLOWED = {('balance', 'settle'), ('settle', 'swing_up'), ('swing_up', 'balance'),
           ('swing_up', 'settle')}  # the last: a throw not caught in time


def test_fall_is_detected_and_the_arm_recovers(fall_and_recovery):
    trajectory, supervisor = fall_and_recovery
    changes = phase_changes(trajectory)
    print('fall and recovery:', ', '.join(f'{p} at {t:.2f} s' for t, p in changes))
    assert trajectory.phase[0] == BALANCE  # caught straight away, inside the window
    phases = ['balance'] + [p for _, p in changes]
    assert set(zip(phases, phases[1:], strict=False)) <= ALLOWED
    assert phases[:3] == ['balance', 'settle', 'swing_up'] and 'balance' in phases[3:]
    assert changes[0][0] < 0.5  # the fall is noticed quickly
    assert supervisor.falls + supervisor.timeouts == phases.count('settle') >= 1
    assert supervisor.catches == phases.count('balance') >= 2
    # Settled: hanging (some whole turns away, maybe) and still when swinging up again.
    for k in np.flatnonzero(np.diff(trajectory.phase) != 0) + 1:
        if trajectory.phase[k] == SWING_UP:
            x = trajectory.x[k]
            assert abs(math.remainder(x[0] + math.pi / 2, 2 * math.pi)) < 0.1
            assert abs(math.remainder(x[2], 2 * math.pi)) < 0.1
            assert abs(x[1]) < 0.5 and abs(x[3]) < 0.5
    # Balanced again, link 2 upright, for at least the last 10 s of the run.
    assert phases[-1] == 'balance' and changes[-1][0] < trajectory.t[-1] - 10.0
    last = trajectory.t > changes[-1][0] + 2.0
    upright = trajectory.x[last, 0] + trajectory.x[last, 2] - math.pi / 2
    assert np.abs(np.remainder(upright + math.pi, 2 * math.pi) - math.pi).max() < 0.05


# ------------------------------------------------------------- mode change in balance
SWITCH_K = 5000  # 10 s: well into the balance
SWITCHES = [('none', 'integral'), ('none', 'conditional'), ('integral', 'conditional'),
            ('conditional', 'integral')]


ENSEMBLE = range(8)


def switched_run(source, target, ideal, duration=20.0, run=0, **change):
    settings = SupervisorSettings(integrator_mode=source, disturbance_voltage=-1.6)
    change = change or {'integrator_mode': target}

    def hook(k, supervisor):
        if k == SWITCH_K:
            assert supervisor.phase == 'balance'
            supervisor.configure(**change)

    extra = {'counts_per_rev': None, 'epsilon': None} if ideal else {}
    return simulate(perturbed(LoopConfig(duration=duration, supervisor=settings, **extra), run),
                    on_sample=hook)


def switch_steps(runs) -> tuple[np.ndarray, np.ndarray]:
    """(|V_k - V_k-1| at the switch per run, every |V_j - V_j-1| of the second after it)."""
    k = SWITCH_K
    at = np.array([abs(r.voltage[k] - r.voltage[k - 1]) for r in runs])
    later = np.concatenate([np.abs(np.diff(r.voltage[k:k + 500])) for r in runs])
    return at, later


@pytest.mark.parametrize('source, target', SWITCHES)
def test_mode_change_with_exact_sensing_keeps_the_voltage_continuous(source, target):
    base = lab_run(source, 0.25, ideal_sensing=True)
    run = switched_run(source, target, True)
    k = SWITCH_K
    np.testing.assert_array_equal(run.voltage[:k], base.voltage[:k])
    bump = run.voltage[k] - base.voltage[k]  # against the same sample without the change
    step = run.voltage[k] - run.voltage[k - 1]
    print(f'{source} -> {target} (exact): bump {bump:+.4f} V, step {step:+.4f} V')
    assert abs(bump) < 0.05
    assert abs(step) < 0.005
    assert np.all(run.phase[run.t >= run.catch_time()] == BALANCE)
    upright = run.x[k:, 0] + run.x[k:, 2] - math.pi / 2
    assert np.abs(upright).max() < 0.1


@pytest.mark.parametrize('source, target', SWITCHES)
def test_mode_change_with_encoders_keeps_the_arm_up_and_the_step_ordinary(source, target):
    """With quantised sensing each sample's voltage moves by up to about a volt (the
    velocity estimate's noise through the gains), so the switch is judged over an
    ensemble: its step is no larger than the ordinary steps that follow it."""
    runs = [switched_run(source, target, False, run=i) for i in ENSEMBLE]
    k = SWITCH_K
    at, later = switch_steps(runs)
    print(f'{source} -> {target} (encoders): step at the switch median {np.median(at):.3f} V,'
          f' ordinary steps median {np.median(later):.3f} V, p99 {np.percentile(later, 99):.3f}')
    assert np.median(at) <= np.percentile(later, 99)
    upright = [np.abs(r.x[k:, 0] + r.x[k:, 2] - math.pi / 2).max() for r in runs]
    assert np.median(upright) < 0.1
    for run in runs:
        assert np.all(run.phase[run.t >= run.catch_time()] == BALANCE)
        if target == 'integral':
            t, mean_abs = moving_mean(run.t, np.abs(run.x[:, 0] - TARGET_Q1))
            assert mean_abs[-1] < 0.01  # and the offset is gone 10 s later


def test_mu_change_with_exact_sensing_keeps_the_voltage_continuous():
    base = lab_run('conditional', 0.25, ideal_sensing=True)
    run = switched_run('conditional', None, True, duration=10.5, law_params=(('mu', 0.15),))
    k = SWITCH_K
    assert run.phase[k] == BALANCE
    assert abs(run.voltage[k] - base.voltage[k]) < 0.005
    assert np.all(run.phase[k:] == BALANCE)


def test_mu_change_with_encoders_is_an_ordinary_step():
    # The law is matched to the last output, so the step at the change is an ordinary
    # sample-to-sample step of the new, higher-gain law.
    runs = [switched_run('conditional', None, False, duration=10.5, run=i,
                         law_params=(('mu', 0.15),)) for i in ENSEMBLE]
    at, later = switch_steps(runs)
    print(f'mu 0.25 -> 0.15 (encoders): step median {np.median(at):.4f} V, 99th percentile '
          f'of the next second {np.percentile(later, 99):.4f} V')
    assert np.median(at) <= np.percentile(later, 99)
    for run in runs:
        assert np.all(run.phase[SWITCH_K:] == BALANCE)


# ------------------------------------------------------------------ another target
def test_model_gain_target_of_60_degrees_is_reached_and_held_after_a_change():
    settings = SupervisorSettings(integrator_mode='integral', gain_source='model',
                                  disturbance_voltage=-1.6)

    def retarget(k, supervisor):
        if k == 2500:  # 5 s, balancing at 75 deg
            supervisor.configure(target_q1=TARGET_60)

    run = simulate(LoopConfig(duration=25.0, supervisor=settings), on_sample=retarget)
    assert np.all(run.phase[run.t >= run.catch_time()] == BALANCE)
    t, mean_abs = moving_mean(run.t, np.abs(run.x[:, 0] - TARGET_60))
    reached = t[(t > 5.0) & (mean_abs < 0.01)][0]
    print(f'retarget 75 -> 60 deg at 5 s: 1 s mean |q1 - 60 deg| below 0.01 rad at '
          f'{reached:.2f} s')
    assert reached < 15.0
    assert mean_abs[t > 15.0].max() < 0.01
    link2 = run.x[:, 0] + run.x[:, 2] - math.pi / 2
    assert np.abs(link2[run.t > 15.0]).max() < 0.02


def test_model_gain_target_of_60_degrees_from_a_swing_up():
    # The default swing-up gains (60, 9) are tuned for 75 deg; for 60 deg, kp = 70, kd = 8
    # bring link 2 into the catch window slowly enough to be held.
    settings = SupervisorSettings(integrator_mode='integral', gain_source='model',
                                  target_q1=TARGET_60, disturbance_voltage=-1.6,
                                  swing_up_kp=70.0, swing_up_kd=8.0)
    run = simulate(LoopConfig(duration=30.0, supervisor=settings))
    catch = run.catch_time()
    assert catch is not None and catch < 5.0
    assert np.all(run.phase[run.t >= catch] == BALANCE)
    t, mean_abs = moving_mean(run.t, np.abs(run.x[:, 0] - TARGET_60))
    assert mean_abs[t > 20.0].max() < 0.01


@pytest.mark.parametrize('method', ['pfl', 'energy'])
def test_step_gives_the_numbers_of_update_and_the_phase_it_leaves(method):
    # The estimates of a lab run (swing-up, catch, balance; a fall with the large
    # disturbance), fed to two supervisors, one through each entry.
    run = lab_run('conditional', duration=4.0)
    settings = SupervisorSettings(disturbance_voltage=-1.6, swing_up_method=method,
                                  gain_source='model' if method == 'energy' else 'thesis')
    stepped, reference = Supervisor(settings), Supervisor(settings)
    for t, x in zip(run.t, run.xhat, strict=True):
        command = reference.update(t, x)
        voltage, u_law, disturbance, state = stepped.step(t, tuple(x))
        assert stepped.phase == command.phase
        assert state == command.state
        np.testing.assert_array_equal((voltage, u_law, disturbance),
                                      (command.voltage, command.u_law, command.disturbance))
    assert stepped.catches == reference.catches >= 1
