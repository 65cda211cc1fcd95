"""Rig effects of the plant, each against an analytic or independent expectation."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_model.model import HANGING, NOMINAL, energy, upright_equilibrium
from pendubot_sim.effects import (
    NO_EFFECTS,
    RIG_DEFAULTS,
    FirstOrderLag,
    PlantEffects,
    RigSettings,
    TorqueDisturbances,
    build_rig,
    dac_output,
)
from pendubot_sim.plant import Plant
from pendubot_sim.sim_node import PARAMETERS

DT = 0.002
HANG = (HANGING[0], 0.0, HANGING[1], 0.0)


def run(plant: Plant, commands: list[float]) -> list[float]:
    return [plant.step(v, DT) for v in commands]


def shoulder_acceleration_free_elbow(net_torque: float, q2: float = 0.0) -> float:
    """q1ddot at rest with link 2 free and no gravity torque: (D^-1 [tau, 0])_1."""
    p = NOMINAL
    d11 = p.th1 + p.th2 + 2 * p.th3 * math.cos(q2)
    d12 = p.th2 + p.th3 * math.cos(q2)
    return p.th2 * net_torque / (d11 * p.th2 - d12 ** 2)


# ----------------------------------------------------------------------------- friction
@pytest.mark.parametrize('voltage', [0.05, -0.1, 0.149])
def test_coulomb_friction_holds_a_still_joint_below_its_threshold(voltage):
    plant = Plant(NOMINAL.with_changes(coulomb=(0.15, 0.0)), HANG)
    run(plant, [voltage] * 500)
    assert plant.x[:2] == HANG[:2]  # the shoulder exactly still
    assert abs(plant.x[2]) < 1e-9  # the elbow, free, feels only cos(-pi/2) ~ 6e-17 of g


def test_above_the_coulomb_level_the_joint_accelerates_with_the_net_torque():
    fc, v, t = 0.15, 0.4, 0.02
    plant = Plant(NOMINAL.with_changes(coulomb=(fc, 0.0)), HANG)
    run(plant, [v] * round(t / DT))
    expected = 0.5 * shoulder_acceleration_free_elbow(v - fc) * t ** 2
    assert plant.x[0] - HANG[0] == pytest.approx(expected, rel=0.02)
    frictionless = Plant(NOMINAL, HANG)
    run(frictionless, [v] * round(t / DT))
    assert frictionless.x[0] - HANG[0] == pytest.approx(
        0.5 * shoulder_acceleration_free_elbow(v) * t ** 2, rel=0.02)


def test_stiction_holds_above_the_coulomb_level_until_the_break_away_torque():
    sticky = NOMINAL.with_changes(coulomb=(0.1, 0.0), static=(0.3, 0.0))
    held = Plant(sticky, HANG)
    run(held, [0.25] * 300)
    assert held.x[:2] == HANG[:2] and abs(held.x[2]) < 1e-9
    slipping = Plant(NOMINAL.with_changes(coulomb=(0.1, 0.0)), HANG)
    run(slipping, [0.25] * 300)
    assert slipping.x[0] - HANG[0] > 0.01
    broken = Plant(sticky, HANG)
    run(broken, [0.35] * 10)  # breaks away, then slides against Coulomb (0.1), not 0.3
    expected = 0.5 * shoulder_acceleration_free_elbow(0.35 - 0.1) * (10 * DT) ** 2
    assert broken.x[0] - HANG[0] == pytest.approx(expected, rel=0.05)


def test_a_swinging_arm_with_stick_slip_friction_stops_and_never_gains_energy():
    params = NOMINAL.with_changes(coulomb=(0.15, 0.01), static=(0.2, 0.02), viscous=(0.02, 0))
    plant = Plant(params, (-1.0, 0.0, 0.8, 0.0))
    energies = [energy(np.array(plant.x), params)]
    for _ in range(5000):
        plant.step(0.0, DT)
        energies.append(energy(np.array(plant.x), params))
    assert max(np.diff(energies)) < 1e-6
    # At rest where gravity needs no more than the friction can hold.
    assert abs(plant.x[1]) < 1e-9 and abs(plant.x[3]) < 0.05


# ------------------------------------------------------------------------- delay, D/A
@pytest.mark.parametrize('n', [1, 3])
def test_delay_shifts_the_applied_voltage_by_exactly_n_samples(n):
    commands = [0.1 * k - 2.0 for k in range(40)]
    applied = run(Plant(NOMINAL, HANG, effects=PlantEffects(delay_samples=n)), commands)
    assert applied == [0.0] * n + commands[:-n]
    delayed, reference = Plant(NOMINAL, HANG, effects=PlantEffects(delay_samples=n)), \
        Plant(NOMINAL, HANG)
    run(delayed, commands)
    run(reference, [0.0] * n + commands[:-n])
    assert delayed.x == reference.x


def test_delay_in_the_closed_loop_shifts_the_amplifier_output_by_n_samples():
    traj = simulate(LoopConfig(duration=0.5, rig=RigSettings(delay_samples=2)))
    np.testing.assert_array_equal(traj.applied[2:], np.clip(traj.voltage[:-2], -10, 10))
    np.testing.assert_array_equal(traj.applied[:2], [0.0, 0.0])


def test_dac_levels_are_whole_codes_of_the_converter():
    lsb = 20.0 / 4096
    values = np.linspace(-12.0, 12.0, 2001)
    out = np.array([dac_output(v, 12, 10.0) for v in values])
    codes = out / lsb
    np.testing.assert_array_equal(codes, np.round(codes))
    assert codes.min() == -2048 and codes.max() == 2047
    inside = np.abs(values) < 10.0 - lsb
    assert np.max(np.abs(out[inside] - values[inside])) <= lsb / 2 + 1e-12
    assert dac_output(0.123456, 0, 10.0) == 0.123456
    assert run(Plant(effects=PlantEffects(dac_bits=8)), [1.0])[0] == 13 * 20.0 / 256


# ----------------------------------------------------------------------- amplifier lag
def test_the_amplifier_lag_has_the_first_order_step_response():
    tau, h = 0.004, 0.0005
    lag = FirstOrderLag(tau)
    means = [lag.advance(1.0, h) for _ in range(40)]
    t = h * np.arange(41)
    y = 1.0 - np.exp(-t / tau)
    assert lag.y == pytest.approx(y[-1], abs=1e-12)
    # The mean over each interval is the integral of the response divided by h.
    integral = t[1:] - tau * (1 - np.exp(-t[1:] / tau))
    np.testing.assert_allclose(means, np.diff(np.concatenate([[0.0], integral])) / h,
                               atol=1e-12)


def test_a_lagged_amplifier_moves_the_arm_later_by_about_its_time_constant():
    tau, v = 0.01, 1.0
    lagged = Plant(NOMINAL, HANG, effects=PlantEffects(amplifier_time_constant=tau))
    ideal = Plant(NOMINAL, HANG)
    run(lagged, [v] * 50)
    run(ideal, [v] * 50)
    # Small motion: q1 - q1_0 ~ a (t^2 / 2) for the ideal and a ((t - tau)^2 / 2 + ...)
    # for the lag, so the displacements' ratio is close to ((t - tau) / t)^2.
    t = 50 * DT
    ratio = (lagged.x[0] - HANG[0]) / (ideal.x[0] - HANG[0])
    exact = (t * t / 2 - tau * t + tau * tau * (1 - math.exp(-t / tau))) / (t * t / 2)
    assert ratio == pytest.approx(exact, rel=0.02)


# ------------------------------------------------------------------------ noise, pulses
def test_torque_noise_is_reproducible_by_seed_and_has_the_right_variance():
    sigma = 0.3
    draws = [TorqueDisturbances(PlantEffects(torque_noise=sigma, effects_seed=7)).noise()
             for _ in range(3)]
    assert draws[0] == draws[1] == draws[2]
    noise = TorqueDisturbances(PlantEffects(torque_noise=sigma, effects_seed=7))
    values = np.array([noise.noise() for _ in range(20000)])
    assert values.std() == pytest.approx(sigma, rel=0.03)
    assert abs(values.mean()) < 4 * sigma / math.sqrt(values.size)
    other = TorqueDisturbances(PlantEffects(torque_noise=sigma, effects_seed=8))
    assert other.noise() != values[0]


def test_the_noise_acts_as_a_torque_held_over_each_sample():
    effects = PlantEffects(torque_noise=0.2, effects_seed=3)
    noisy = Plant(NOMINAL, HANG, effects=effects)
    shadow = random.Random(2 * 3 + 1)  # the documented stream: seed 2 s + 1
    manual = Plant(NOMINAL, HANG)
    for k in range(200):
        v = math.sin(0.05 * k)
        noisy.step(v, DT)
        manual.set_hidden_torque(shadow.gauss(0.0, 0.2))
        manual.step(v, DT)
    assert noisy.x == pytest.approx(manual.x, abs=1e-12)


def test_pulses_have_the_amplitude_width_and_spacing_asked_for():
    effects = PlantEffects(pulse_amplitude=0.8, pulse_width=0.05, pulse_interval=0.5,
                           effects_seed=11)
    pulses = TorqueDisturbances(effects)
    values = np.array([pulses.pulse(k * DT) for k in range(10000)])
    assert set(np.unique(values)) <= {-0.8, 0.0, 0.8}
    on = np.flatnonzero(values != 0.0)
    starts = on[np.concatenate([[True], np.diff(on) > 1])]
    ends = on[np.concatenate([np.diff(on) > 1, [True]])]
    widths = (ends - starts + 1) * DT
    np.testing.assert_allclose(widths[:-1], 0.05, atol=DT + 1e-12)
    gaps = np.diff(starts) * DT
    assert gaps.min() >= 0.25 - DT and gaps.max() <= 0.75 + DT
    assert 27 <= len(starts) <= 80  # 20 s at one per 0.25-0.75 s
    assert (values[starts] > 0).any() and (values[starts] < 0).any()
    again = TorqueDisturbances(effects)
    np.testing.assert_array_equal([again.pulse(k * DT) for k in range(10000)], values)


# --------------------------------------------------------------------- model mismatch
def test_th_scale_changes_the_true_arm_only():
    scale = (1.1, 0.9, 1.05, 0.92, 1.08)
    params, effects = build_rig(NOMINAL, {'th_scale': scale})
    for i in range(5):
        assert getattr(params, f'th{i + 1}') == getattr(NOMINAL, f'th{i + 1}') * scale[i]
    assert effects == NO_EFFECTS
    # The true arm is held upright by its own th4 (an independent equilibrium check).
    eq = upright_equilibrium(math.radians(75))
    holding = params.th4 * params.g0 * math.cos(eq.q1)
    plant = Plant(params, tuple(eq.x))
    run(plant, [holding] * 50)
    assert max(abs(plant.x[i] - eq.x[i]) for i in range(4)) < 1e-9
    nominal_hold = Plant(params, tuple(eq.x))
    run(nominal_hold, [eq.voltage] * 50)
    assert abs(nominal_hold.x[0] - eq.q1) > 1e-4


def test_rig_settings_are_checked():
    with pytest.raises(ValueError, match='unknown rig setting'):
        build_rig(NOMINAL, {'colomb': (0.1, 0.0)})
    with pytest.raises(ValueError, match='th_scale needs 5'):
        build_rig(NOMINAL, {'th_scale': (1.0, 1.0)})
    with pytest.raises(ValueError, match='non-negative'):
        build_rig(NOMINAL, {'coulomb': (-0.1, 0.0)})
    with pytest.raises(ValueError, match='positive definite'):
        build_rig(NOMINAL, {'th_scale': (0.1, 0.1, 3.0, 1.0, 1.0)})
    with pytest.raises(ValueError, match='delay_samples'):
        PlantEffects(delay_samples=-1)
    with pytest.raises(ValueError, match='torque_noise'):
        PlantEffects(torque_noise=math.nan)


def test_every_effect_defaults_off_and_the_loop_config_names_them_as_the_sim():
    config = LoopConfig()
    assert config.true_rig() == (NOMINAL, NO_EFFECTS)
    for name, default in RIG_DEFAULTS.items():
        assert config.setting(name) == getattr(config.rig, name) == default
    sim = {s.name: s.default for s in PARAMETERS}
    assert {name: sim[name] for name in RIG_DEFAULTS} == RIG_DEFAULTS


def test_effects_in_the_closed_loop_repeat_exactly():
    config = LoopConfig(duration=1.0, rig=RigSettings(
                            coulomb=(0.1, 0.01), torque_noise=0.05, pulse_amplitude=0.5,
                            pulse_interval=0.3, dac_bits=12, amplifier_time_constant=0.002,
                            delay_samples=1, th_scale=(1.05, 0.95, 1.0, 1.02, 0.98)),
                        supervisor=SupervisorSettings(disturbance_voltage=-1.6))
    a, b = simulate(config), simulate(config)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, simulate(LoopConfig(duration=1.0)).x)
