"""The reset and enable services' logic, free of ROS: the sim's reset made at the next step
with the arm at rest and the same encoder zeros, the controller's enable switch (0 V while
idle, a settle and a new swing-up when enabled again), repeats and refusals."""

from __future__ import annotations

import math

import pytest

from pendubot_controller.enable_gate import IDLE, EnableGate
from pendubot_controller.supervisor import SETTLE, SWING_UP, Supervisor, SupervisorSettings
from pendubot_model.model import HANGING, NOMINAL
from pendubot_sim.effects import PlantEffects
from pendubot_sim.encoders import Encoders
from pendubot_sim.plant import Plant
from pendubot_sim.reset_request import ResetRequests

pytestmark = pytest.mark.unit

REST = (HANGING[0], 0.0, HANGING[1], 0.0)


def test_a_reset_is_made_once_at_the_next_step_and_a_repeat_is_the_same_reset() -> None:
    resets = ResetRequests()
    assert resets.take() is False
    ok, message = resets.request()
    assert ok and 'next step' in message
    ok, message = resets.request()
    assert ok and 'pending already' in message
    assert resets.take() is True
    assert resets.take() is False
    assert (resets.requested, resets.made) == (2, 1)


def test_a_stopping_sim_refuses_a_reset_and_says_why() -> None:
    resets = ResetRequests()
    ok, message = resets.request(stopping=True)
    assert not ok and 'stopping' in message
    assert resets.take() is False


def test_a_restarted_plant_is_at_rest_where_it_started_with_the_same_encoder_zeros() -> None:
    plant = Plant(NOMINAL, REST, effects=PlantEffects(delay_samples=3,
                                                      amplifier_time_constant=0.01))
    encoders = Encoders(1250, (REST[0], REST[2]))
    for _ in range(400):
        plant.step(5.0, 0.002)
    assert abs(plant.x[0] - REST[0]) > 0.5  # driven far away
    plant.restart(REST)
    assert plant.x == REST
    assert encoders.counts(plant.x[0], plant.x[2]) == (0, 0)
    for _ in range(50):  # no delayed 5 V and no lagging amplifier output left: it stays
        plant.step(0.0, 0.002)
    assert max(abs(a - b) for a, b in zip(plant.x, REST, strict=True)) < 1e-9


def test_disabled_the_controller_commands_0_v_idle_and_the_supervisor_waits() -> None:
    sup = Supervisor(SupervisorSettings(disturbance_voltage=-1.6))
    gate = EnableGate(sup)
    assert gate.update(0.0, REST).phase == SWING_UP
    ok, message = gate.request(False)
    assert ok and '0 V' in message
    for k in range(1, 100):
        cmd = gate.update(k * 0.002, (0.3, 1.0, 0.2, -2.0))
        assert (cmd.voltage, cmd.u_law, cmd.disturbance, cmd.phase) == (0.0, 0.0, 0.0, IDLE)
    assert sup.phase == SWING_UP and sup.catches == 0  # not stepped while idle
    ok, message = gate.request(False)
    assert ok and 'already' in message and gate.disables == 1


def test_enabled_again_it_settles_and_then_swings_up() -> None:
    sup = Supervisor()
    gate = EnableGate(sup)
    gate.request(False)
    gate.update(0.0, REST)
    ok, message = gate.request(True)
    assert ok and 'swung up again' in message
    assert gate.update(0.002, REST).phase == SETTLE
    phases = [gate.update(0.002 * k, REST).phase for k in range(2, 3000)]
    assert SWING_UP in phases  # a hanging arm at rest is thrown again after its settle
    ok, message = gate.request(True)
    assert ok and message == 'enabled already'


def test_a_stopping_controller_refuses_and_a_bad_estimate_is_refused_while_idle() -> None:
    gate = EnableGate(Supervisor())
    ok, message = gate.request(False, stopping=True)
    assert not ok and 'stopping' in message and gate.enabled
    gate.request(False)
    with pytest.raises(ValueError, match='finite'):
        gate.update(0.0, (math.nan, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='finite time'):
        gate.update(math.inf, REST)
