"""The energy swing-up on rigs that are not ideal, its parts, and the retry/settle logic."""

from __future__ import annotations

from dataclasses import fields, replace
import math

import numpy as np
import pytest

from pendubot_controller.settings import SETTING_SPECS
from pendubot_controller.supervisor import BALANCE, PHASES, SupervisorSettings
from pendubot_controller.swing_up.capture import (
    CAPTURE_POLES,
    CATCH_TILT,
    PflCapture,
    in_capture_basin,
    unstable_mode,
)
from pendubot_controller.swing_up.energy import (
    EnergyGains,
    EnergyStrategy,
    EnergySwingUp,
    LinkTwoEstimate,
)
from pendubot_controller.swing_up.pfl import PflStrategy, SwingUpGains
from pendubot_controller.swing_up.shared import LinkOneDisturbance, link2_energy
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import perturbed
from pendubot_model.model import NOMINAL, upright_error, wrap_angle

THESIS_D = -1.6
#: The rig the swing-up is designed for (docs/swing-up.md).
FRICTION_DELAY = {'coulomb': (0.15, 0.0), 'viscous': (0.02, 0.0), 'delay_samples': 1}
RIGS = {
    'friction+delay': FRICTION_DELAY,
    'th+10%': {**FRICTION_DELAY, 'th_scale': (1.1,) * 5},
    'th-10%': {**FRICTION_DELAY, 'th_scale': (0.9,) * 5},
}


def energy_settings(target_deg: float, mode: str = 'integral', **kw) -> SupervisorSettings:
    return SupervisorSettings(integrator_mode=mode, gain_source='model',
                              target_q1=math.radians(target_deg), swing_up_method='energy',
                              disturbance_voltage=THESIS_D, **kw)


def traj_upright_error(traj) -> np.ndarray:
    return np.array([upright_error(q1, q2) for q1, q2 in traj.x[:, 0::2]])


@pytest.mark.parametrize('rig', sorted(RIGS))
@pytest.mark.parametrize('target_deg', [60.0, 90.0, 110.0])
def test_caught_within_5_s_and_balanced_from_any_of_a_few_starts(target_deg, rig):
    # Three ensemble members (start and encoder zero moved within a count): success is
    # asserted for each, catch times and balance quality only far from their spread.
    config = LoopConfig(duration=7.0, supervisor=energy_settings(
        target_deg, disturbance_in_swing_up=True)).with_changes(**RIGS[rig])
    for run in range(3):
        traj = simulate(perturbed(config, run))
        caught = traj.catch_time()
        assert caught is not None and caught < 5.0, f'run {run}: caught at {caught}'
        after = traj.t >= caught
        assert np.all(traj.phase[after] == PHASES.index(BALANCE)), f'run {run} fell'
        assert traj_upright_error(traj)[traj.t > traj.t[-1] - 2.0].max() < 0.2
        q1_error = [abs(wrap_angle(q - math.radians(target_deg)))
                    for q in traj.x[traj.t > traj.t[-1] - 1.0, 0]]
        assert max(q1_error) < 0.3  # the integral law holds the target despite d


@pytest.mark.parametrize('th_scale, target_deg', [
    ((1.0, 1.1, 1.0, 1.0, 1.0), 90.0),   # link 2's inertia th2 10 % high
    ((1.0, 1.1, 1.0, 1.0, 1.0), 60.0),
    ((1.0, 1.0, 1.0, 1.0, 0.9), 110.0),  # link 2's gravity term th5 10 % low
])
def test_link_2_parameters_off_by_10_percent_are_caught_within_5_s(th_scale, target_deg):
    # Link 2's own pendulum (th5 g0 / th2) 10 % off the model: without the estimate of it
    # from the swings these were never caught in time (docs/swing-up.md).
    config = LoopConfig(duration=7.0, supervisor=energy_settings(
        target_deg, disturbance_in_swing_up=True)).with_changes(th_scale=th_scale,
                                                                **FRICTION_DELAY)
    for run in range(3):
        traj = simulate(perturbed(config, run))
        caught = traj.catch_time()
        assert caught is not None and caught < 5.0, f'run {run}: caught at {caught}'
        assert np.all(traj.phase[traj.t >= caught] == PHASES.index(BALANCE)), f'run {run}'
        assert traj_upright_error(traj)[traj.t > traj.t[-1] - 1.0].max() < 0.3


@pytest.mark.parametrize('rig', ['nominal', 'friction+delay'])
@pytest.mark.parametrize('th_scale, target_deg, runs', [
    ((1.0, 0.9, 1.0, 1.0, 1.0), 75.0, (1, 2)),  # caught turning back, then fell
    ((1.0, 0.9, 1.0, 1.0, 1.0), 90.0, (0, 1)),
    ((1.0, 1.1, 1.0, 1.0, 1.0), 60.0, (1, 2)),
    ((1.0, 1.0, 1.0, 1.0, 0.9), 60.0, (1, 2)),
    ((1.0, 1.0, 1.0, 1.0, 1.1), 90.0, (2,)),     # never caught in 7 s
    ((1.0, 1.0, 1.0, 1.0, 1.1), 75.0, (2,)),
])
def test_the_th2_and_th5_cases_that_fell_or_were_never_caught_now_balance(
        th_scale, target_deg, runs, rig):
    # The ensemble members of docs/swing-up.md's "one th_i off by 10 %" table that failed
    # with the elliptical catch (a catch of link 2 0.3 rad off and turning back, then a
    # fall; or no catch in 7 s): caught within 5 s and balanced to the end.
    extra = FRICTION_DELAY if rig == 'friction+delay' else {}
    config = LoopConfig(duration=7.0, supervisor=energy_settings(
        target_deg, disturbance_in_swing_up=True)).with_changes(th_scale=th_scale, **extra)
    for run in runs:
        traj = simulate(perturbed(config, run))
        caught = traj.catch_time()
        assert caught is not None and caught < 5.0, f'run {run}: caught at {caught}'
        assert np.all(traj.phase[traj.t >= caught] == PHASES.index(BALANCE)), f'run {run}'
        assert traj_upright_error(traj)[traj.t > traj.t[-1] - 2.0].max() < 0.2


def test_the_disturbance_in_balance_only_is_caught_as_well():
    config = LoopConfig(duration=6.0, supervisor=energy_settings(75.0)).with_changes(
        **FRICTION_DELAY)
    for run in range(2):
        traj = simulate(perturbed(config, run))
        assert traj.catch_time() is not None and traj.catch_time() < 5.0
        assert traj_upright_error(traj)[-500:].max() < 0.2


def test_the_thesis_swing_up_stays_the_default():
    s = SupervisorSettings()
    assert (s.swing_up_method, s.swing_up_kp, s.swing_up_kd) == ('pfl', 60.0, 9.0)


def test_settle_stops_a_spinning_arm_then_swings_up_again():
    spinning = (0.5, -8.0, 2.0, 30.0)  # link 2 whirling at 30 rad/s
    traj = simulate(LoopConfig(duration=12.0, x0=spinning, supervisor=energy_settings(
        90.0, disturbance_in_swing_up=True)))
    phase = traj.phase
    assert phase[0] == PHASES.index('settle')
    start = np.flatnonzero(phase == PHASES.index('swing_up'))[0]
    # The arm was brought to hang: link 1 still near straight down, link 2's energy low.
    x = traj.x[start]
    assert abs(wrap_angle(x[0] + math.pi / 2)) < 0.15 and abs(x[1]) < 0.5
    assert link2_energy(x) < -0.7 * NOMINAL.th5 * NOMINAL.g0
    assert traj.catch_time() is not None
    assert traj_upright_error(traj)[-500:].max() < 0.2


def test_a_swing_up_not_caught_in_time_settles_and_retries_with_another_energy():
    # Far too little energy: link 2 never reaches the top, so the first try times out;
    # the retry (+0.6, energy target 1.0) catches.
    seen = {}

    def watch(k, supervisor):
        seen['timeouts'] = supervisor.timeouts
        seen['ratio'] = supervisor.swing_up.pump.gains.energy_ratio

    settings = energy_settings(75.0, swing_up_energy=0.4, retry_energy_step=0.6)
    traj = simulate(LoopConfig(duration=14.0, supervisor=settings), on_sample=watch)
    assert seen['timeouts'] == 1
    assert seen['ratio'] == pytest.approx(1.0)
    phases = traj.phase
    first_settle = np.flatnonzero(phases == PHASES.index('settle'))[0]
    assert traj.t[first_settle] == pytest.approx(settings.swing_up_timeout, abs=0.01)
    assert traj.catch_time() is not None and traj.catch_time() > traj.t[first_settle]
    assert traj_upright_error(traj)[-500:].max() < 0.2


def test_a_thesis_throw_that_misses_is_given_up_settled_and_thrown_again():
    # The first throw is spoiled: -4 V on the motor while it lasts, as a push or commands
    # stalled on a busy machine would. Link 1 held at the target keeps link 2 swinging, so
    # without a timeout the arm would never be caught; after swing_up_timeout it settles,
    # and the next throw (the thesis's -1.6 V on the motor during balance only) catches.
    seen = {'timeouts': []}

    def spoil_the_first_throw(k, supervisor):
        if k == 0:
            supervisor.configure(disturbance_voltage=-4.0, disturbance_in_swing_up=True)
        elif supervisor.timeouts == 1 and supervisor.settings.disturbance_in_swing_up:
            supervisor.configure(disturbance_voltage=THESIS_D, disturbance_in_swing_up=False)
        seen['timeouts'].append(supervisor.timeouts)

    settings = SupervisorSettings(integrator_mode='conditional', disturbance_voltage=THESIS_D)
    assert (settings.swing_up_method, settings.swing_up_timeout) == ('pfl', 3.0)
    traj = simulate(LoopConfig(duration=20.0, supervisor=settings),
                    on_sample=spoil_the_first_throw)
    settles = np.flatnonzero(traj.phase == PHASES.index('settle'))
    assert settles.size, 'the missed throw was never given up'
    first_settle = settles[0]
    assert traj.t[first_settle] == pytest.approx(3.0, abs=0.01)
    assert max(seen['timeouts']) == 1
    assert traj.catch_time() is not None and traj.catch_time() > traj.t[first_settle]
    assert traj_upright_error(traj)[-500:].max() < 0.2


# -------------------------------------------------------------------------------- parts
def test_the_input_error_observer_follows_a_constant_error_with_its_time_constant():
    dt, L, d = 0.002, 30.0, -72.0
    dob = LinkOneDisturbance(L)
    w, v = 0.0, 5.0
    dob.advance(w, 0.0)
    estimates = []
    for _ in range(200):
        dob.v_last = v
        w += (v + d) * dt  # q1'' = v + d
        estimates.append(dob.advance(w, dt))
    t = dt * np.arange(1, 201)
    # Discrete first-order lag: d_hat_k = d (1 - (1 - L dt)^k).
    np.testing.assert_allclose(estimates, d * (1 - (1 - L * dt) ** np.arange(1, 201)),
                               rtol=1e-9, atol=1e-9)
    assert estimates[-1] == pytest.approx(d, rel=1e-4)
    assert abs(estimates[round(1 / (L * dt)) - 1] / d - (1 - math.exp(-1))) < 0.02
    assert t[-1] > 10 / L


def test_the_link_2_estimate_finds_a_pendulum_frequency_10_percent_off():
    # Link 1 held still: link 2 swings as a pendulum w' = -a cos(theta); fine RK4 steps
    # of that, sampled at 500 Hz, must give back a (the b regressor is zero, b stays);
    # near hanging sin(theta) hardly changes, so the prior weighs, 2 % of a off at most
    # (without the dead zone, which would keep 1 % of a back).
    a0, b0 = 58.3, 0.9
    a_true = 1.1 * a0
    est = LinkTwoEstimate(a0, b0, dead_zone=0.0)
    q1, theta, w, h = 0.3, -math.pi / 2 + 2.8, 0.0, 0.002 / 20  # a swing of 160 deg

    def f(th, om):
        return om, -a_true * math.cos(th)

    for k in range(1000):
        est.advance((q1, 0.0, theta - q1, w), 0.0, 0.0 if k == 0 else 0.002)
        for _ in range(20):
            k1 = f(theta, w)
            k2 = f(theta + h / 2 * k1[0], w + h / 2 * k1[1])
            k3 = f(theta + h / 2 * k2[0], w + h / 2 * k2[1])
            k4 = f(theta + h * k3[0], w + h * k3[1])
            theta += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert est.a == pytest.approx(a_true, rel=0.02)
    assert est.b == pytest.approx(b0)


def test_an_apex_short_of_upright_raises_the_energy_target_by_the_missing_energy():
    q1 = math.radians(90.0)
    swing = EnergySwingUp(q1, EnergyGains(apex_gain=0.5))
    tilt = -0.3  # link 2 turns back 0.3 rad short of upright, link 1 still on target
    swing.voltage((q1, 0.0, tilt, 0.2))
    swing.voltage((q1, 0.0, tilt, -0.2))
    assert swing.trim == pytest.approx(0.5 * (1.0 - math.cos(tilt)))
    over = EnergySwingUp(q1, EnergyGains(apex_gain=0.5))
    over.voltage((q1, 0.0, -0.05, 3.0))  # over the top at 3 rad/s: w^2 / 2 too much
    over.voltage((q1, 0.0, 0.05, 3.0))
    a = NOMINAL.th5 * NOMINAL.g0 / NOMINAL.th2
    assert over.trim == pytest.approx(-0.5 * 4.5 / a)


def test_link2_energy_is_minus_and_plus_th5_g0_hanging_and_upright():
    e = NOMINAL.th5 * NOMINAL.g0
    assert link2_energy((-math.pi / 2, 0.0, 0.0, 0.0)) == pytest.approx(-e)
    assert link2_energy((1.0, 0.0, math.pi / 2 - 1.0, 0.0)) == pytest.approx(e)
    assert link2_energy((1.0, 2.0, 0.3, -2.0)) == pytest.approx(e * math.sin(1.3))


@pytest.mark.parametrize('target_deg', [60.0, 75.0, 110.0])
def test_the_capture_law_places_its_poles(target_deg):
    q1 = math.radians(target_deg)
    capture = PflCapture(q1)
    p = NOMINAL
    b = -(p.th3 / p.th2) * math.cos(math.pi / 2 - q1)
    A = np.zeros((5, 5))
    A[0, 1] = A[2, 3] = A[4, 0] = 1.0
    A[3, 2] = p.th5 * p.g0 / p.th2
    B = np.array([0.0, 1.0, 0.0, b, 0.0])
    poles = np.sort(np.linalg.eigvals(A - np.outer(B, capture.K)).real)
    np.testing.assert_allclose(poles, sorted(CAPTURE_POLES), rtol=1e-6)


def test_the_catch_takes_link_2_on_course_to_upright_and_not_one_turning_back():
    q1 = math.radians(90.0)
    a = NOMINAL.th5 * NOMINAL.g0 / NOMINAL.th2
    lam = math.sqrt(a)

    def state(phi, phid, w1=0.0):
        return (q1, w1, phi + math.pi / 2 - q1, phid - w1)

    def caught(x):
        return in_capture_basin(x, q1, a, rate=1.2, window=0.3, rate_link1=1.5)

    assert unstable_mode(state(0.4, -lam * 0.4 + 0.5), a) == pytest.approx(0.5)
    assert caught(state(0.45, -lam * 0.45))            # arriving fast, on course
    assert not caught(state(0.29, 0.0))                # at rest 0.29 rad off: m = 2.2
    assert not caught(state(0.55, -lam * 0.55))        # beyond CATCH_TILT
    assert not caught(state(0.2, -lam * 0.2, w1=1.6))  # link 1 too fast
    # q2 > 0 (phi > 0 here): m < 0 is the adverse side, a third of the bound.
    assert caught(state(0.3, -lam * 0.3 + 1.1))
    assert not caught(state(0.3, -lam * 0.3 - 0.5))
    assert caught(state(0.3, -lam * 0.3 - 0.3))
    # q2 < 0: the sides swap.
    assert caught(state(-0.3, lam * 0.3 - 1.1))
    assert not caught(state(-0.3, lam * 0.3 + 0.5))
    assert CATCH_TILT == 0.5


def test_bad_swing_up_settings_are_refused():
    with pytest.raises(ValueError, match="unknown name 'pump' in pendubot_controller.swing_ups"):
        SupervisorSettings(swing_up_method='pump')
    with pytest.raises(ValueError, match='swing_up_timeout'):
        SupervisorSettings(swing_up_timeout=0.0)
    with pytest.raises(ValueError, match='retry_energy_step'):
        replace(SupervisorSettings(), retry_energy_step=-0.1)


# ----------------------------------------------------------- defaults declared once
SPECS = {spec.name: spec for spec in SETTING_SPECS}


def strategies(settings: SupervisorSettings) -> tuple[PflStrategy, EnergyStrategy]:
    q1 = settings.target_q1
    return PflStrategy(settings, q1, NOMINAL), EnergyStrategy(settings, q1, NOMINAL)


def setting_fields(record) -> dict[str, str]:
    """field -> the supervisor setting it is, of a gain record."""
    return {f.name: f.metadata['setting'] for f in fields(record) if 'setting' in f.metadata}


def test_each_strategy_built_from_the_default_settings_has_the_settings_defaults():
    pfl, energy = strategies(SupervisorSettings())
    assert setting_fields(SwingUpGains) == {'kp': 'swing_up_kp', 'kd': 'swing_up_kd'}
    assert setting_fields(EnergyGains) == {
        'kp': 'swing_up_kp', 'kd': 'swing_up_kd', 'ke': 'swing_up_ke',
        'a_max': 'swing_up_a_max', 'energy_ratio': 'swing_up_energy',
        'coast_angle': 'swing_up_coast', 'apex_gain': 'swing_up_apex_gain'}
    for record in (pfl.gains(), energy.pump.gains, SwingUpGains(), EnergyGains()):
        for name, setting in setting_fields(record).items():
            assert getattr(record, name) == SPECS[setting].default, (record, name)
    assert pfl.gains() == SwingUpGains() and energy.pump.gains == EnergyGains()
    assert energy.dob.bandwidth == LinkOneDisturbance().bandwidth == SPECS['swing_up_dob'].default
    assert SPECS['swing_up_apex_gain'].default == 0.5 and SPECS['swing_up_dob'].default == 50.0


def test_each_strategy_takes_every_gain_from_the_setting_its_record_names():
    # Every setting a record's field is moved off its default, within its range: the
    # strategies' records must show each moved value in the field that names it.
    names = {*setting_fields(SwingUpGains).values(), *setting_fields(EnergyGains).values(),
             'swing_up_dob'}
    moved = {}
    for name in names:
        low, high = SPECS[name].float_range
        moved[name] = SPECS[name].default + 0.25 * (min(high, 2 * SPECS[name].default + 1)
                                                    - SPECS[name].default)
        assert low <= moved[name] <= high and moved[name] != SPECS[name].default
    pfl, energy = strategies(SupervisorSettings(**moved))
    for record in (pfl.gains(), energy.pump.gains):
        for field_name, setting in setting_fields(record).items():
            assert getattr(record, field_name) == moved[setting], (record, field_name)
    assert energy.dob.bandwidth == moved['swing_up_dob']


@pytest.mark.parametrize('record', [SwingUpGains, EnergyGains])
def test_a_gain_outside_its_settings_range_is_refused_by_the_record_too(record):
    for name, setting in setting_fields(record).items():
        low, high = SPECS[setting].float_range
        for bad in (low - 1e-3 - abs(low), high * 1.5 + 1.0, math.nan):
            with pytest.raises(ValueError, match=setting):
                record(**{name: bad})
    with pytest.raises(ValueError, match='swing_up_dob'):
        LinkOneDisturbance(0.0)
