"""A whole controller of one's own in the in-process loop (LoopConfig.controller)."""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
import pickle
import textwrap

import numpy as np
import pytest

from pendubot_controller.law_registry import LawSpecError
from pendubot_controller.own_controller import OwnController, command_of
from pendubot_controller.supervisor import PHASES, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import lab_executor, map_runs, perturbed
from pendubot_model.model import upright_error
from pendubot_sim.effects import RigSettings

EXAMPLE = Path(__file__).resolve().parents[1] / 'docs' / 'examples' / 'own_controller.py'
EXAMPLE_SPEC = f'{EXAMPLE}:SwingUpBalance'
BALANCE = PHASES.index('balance')

CONTROLLERS = '''
import math

class Counting:
    """Holds link 1 with a PD; counts its samples (a fresh one per run shows 1 at t = 0)."""
    made = 0

    def __init__(self):
        Counting.made += 1
        self.samples = 0

    def update(self, t, x):
        self.samples += 1
        return 0.5 * (-math.pi / 2 - x[0]) - 0.2 * x[1] + 0.01 * (self.samples == 1)


class Faulty:
    """Every tenth sample a fault of another kind; otherwise 0.25 V."""
    phase = 'swing_up'
    BAD = (ValueError('boom'), math.nan, math.inf, -math.inf, 'one volt', None, True, [1.0])

    def __init__(self):
        self.k = 0

    def update(self, t, x):
        self.k += 1
        if self.k % 10:
            return 0.25
        bad = self.BAD[(self.k // 10) % len(self.BAD)]
        if isinstance(bad, Exception):
            raise bad
        return bad


class Phased:
    """0.1 V; says balance from t = 0.5 s on, then a phase of its own from t = 1 s."""

    def __init__(self):
        self.phase = 'swing_up'

    def update(self, t, x):
        self.phase = 'balance' if 0.5 <= t < 1.0 else 'swing_up' if t < 0.5 else 'mine'
        return 0.1


class Unphased:
    def update(self, t, x):
        return 0.1


class Broken:
    def __init__(self):
        raise RuntimeError('no gains')

    def update(self, t, x):
        return 0.0


class NoUpdate:
    pass


NOT_CALLABLE = 3.0
'''


@pytest.fixture(scope='module')
def controllers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('own') / 'controllers.py'
    path.write_text(textwrap.dedent(CONTROLLERS))
    return path


def test_the_documented_example_swings_up_and_balances_in_process() -> None:
    traj = simulate(LoopConfig(duration=10.0, controller=EXAMPLE_SPEC))
    assert traj.catch_time() is not None and traj.catch_time() < 1.0
    assert upright_error(traj.x[-1, 0], traj.x[-1, 2]) < math.radians(2.0)
    assert abs(traj.x[-1, 0] - math.radians(75.0)) < math.radians(2.0)
    assert traj.controller_faults == 0
    assert np.all(np.isnan(traj.sigma)) and np.all(np.isnan(traj.zeta))
    np.testing.assert_array_equal(traj.u_law, traj.voltage)  # no disturbance


def test_the_example_commands_0_v_after_a_fall() -> None:
    """Five samples of delay make its balance unstable: once link 2 is 0.8 rad from
    upright its phase is its own ('fallen', -1 in the trajectory) and its command 0 V."""
    traj = simulate(LoopConfig(duration=6.0, controller=EXAMPLE_SPEC,
                               rig=RigSettings(delay_samples=5)))
    balance = np.flatnonzero(traj.phase == BALANCE)
    fallen = balance[-1] + 1
    assert balance[0] > 0 and fallen < len(traj.t)
    assert upright_error(traj.xhat[fallen, 0], traj.xhat[fallen, 2]) > 0.8
    np.testing.assert_array_equal(traj.phase[fallen:], -1)
    np.testing.assert_array_equal(traj.voltage[fallen:], 0.0)


def test_the_disturbance_is_added_in_balance_as_the_supervisor_adds_it() -> None:
    settings = SupervisorSettings(disturbance_voltage=-1.6)
    traj = simulate(LoopConfig(duration=3.0, controller=EXAMPLE_SPEC, supervisor=settings))
    balance = traj.phase == BALANCE
    assert balance.any() and not balance.all()
    np.testing.assert_array_equal(traj.voltage[~balance], traj.u_law[~balance])
    np.testing.assert_array_equal(traj.voltage[balance], traj.u_law[balance] - 1.6)
    swing_up_too = replace(settings, disturbance_in_swing_up=True)
    traj = simulate(LoopConfig(duration=0.2, controller=EXAMPLE_SPEC, supervisor=swing_up_too))
    np.testing.assert_array_equal(traj.voltage, traj.u_law - 1.6)


def test_the_phase_is_the_controllers_own_when_it_is_a_supervisor_phase(controllers) -> None:
    d = SupervisorSettings(disturbance_voltage=0.5)
    traj = simulate(LoopConfig(duration=1.5, controller=f'{controllers}:Phased', supervisor=d))
    expected = np.where(traj.t < 0.5, PHASES.index('swing_up'),
                        np.where(traj.t < 1.0, BALANCE, -1))
    np.testing.assert_array_equal(traj.phase, expected)
    assert traj.catch_time() == 0.5
    np.testing.assert_array_equal(traj.voltage, np.where(traj.phase == BALANCE, 0.6, 0.1))
    unphased = simulate(LoopConfig(duration=0.5, controller=f'{controllers}:Unphased',
                                   supervisor=d))
    assert np.all(unphased.phase == -1) and unphased.catch_time() is None
    np.testing.assert_array_equal(unphased.voltage, 0.6)  # no phase: d at every sample


def test_a_fault_gets_0_v_for_its_sample_is_counted_and_the_run_goes_on(controllers) -> None:
    first = r'at t = 0.0180 s update returned nan, not a finite number: taken as 0 V \(99 such'
    with pytest.warns(UserWarning, match=first):
        traj = simulate(LoopConfig(duration=1.98, controller=f'{controllers}:Faulty'))
    assert len(traj.t) == 991  # the whole run
    faulted = (np.arange(1, 992) % 10) == 0
    assert traj.controller_faults == faulted.sum() == 99
    np.testing.assert_array_equal(traj.voltage[faulted], 0.0)
    np.testing.assert_array_equal(traj.voltage[~faulted], 0.25)
    np.testing.assert_array_equal(traj.applied, traj.voltage)  # within the amplifier


@pytest.mark.parametrize('value, command', [
    (1.5, 1.5), (np.float64(-2.0), -2.0), (np.int64(3), 3.0), (0, 0.0), (math.nan, None),
    (math.inf, None), ('1.0', None), (None, None), (True, None), (np.array([1.0]), None),
    (1 + 0j, None),
])
def test_what_counts_as_a_command(value, command) -> None:
    assert command_of(value) == command


def test_every_run_makes_a_fresh_controller_and_gives_the_same_bits(controllers) -> None:
    config = LoopConfig(duration=0.5, controller=f'{controllers}:Counting')
    first, second = simulate(config), simulate(config)
    assert first.digest() == second.digest()  # the second run did not see the first's state
    assert first.voltage[0] != first.voltage[1]


@pytest.mark.graph
def test_an_ensemble_of_such_runs_is_the_same_on_a_process_pool(controllers) -> None:
    config = LoopConfig(duration=2.0, controller=EXAMPLE_SPEC)
    assert pickle.loads(pickle.dumps(config)) == config  # the spec travels as a string
    jobs = [perturbed(config, i) for i in range(3)]
    here = [t.digest() for t in map_runs(simulate, jobs)]
    with lab_executor(2) as pool:
        there = [t.digest() for t in map_runs(simulate, jobs, pool)]
    assert here == there and len(set(here)) == 3


def test_on_sample_gets_the_controller_object(controllers) -> None:
    seen = []
    simulate(LoopConfig(duration=0.01, controller=f'{controllers}:Counting'),
             on_sample=lambda k, c: seen.append((k, type(c).__name__, c.samples)))
    assert seen == [(0, 'Counting', 0), (1, 'Counting', 1), (2, 'Counting', 2),
                    (3, 'Counting', 3), (4, 'Counting', 4), (5, 'Counting', 5)]


@pytest.mark.parametrize('attr, match', [
    ('Missing', "has no attribute 'Missing'"),
    ('NOT_CALLABLE', 'names a float, not a class or factory'),
    ('NoUpdate', r'made a NoUpdate without an update\(t, xhat\) method'),
    ('Broken', 'making the controller failed: RuntimeError: no gains'),
])
def test_a_spec_that_makes_no_controller_is_refused_with_the_reason(controllers, attr,
                                                                    match) -> None:
    with pytest.raises(LawSpecError, match=match):
        simulate(LoopConfig(duration=0.1, controller=f'{controllers}:{attr}'))


def test_an_unknown_controller_name_lists_the_registered_ones() -> None:
    with pytest.raises(LawSpecError, match='pendubot_controller.controllers'):
        OwnController('no_such_controller')
