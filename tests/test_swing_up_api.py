"""The swing-up interface (docs/swing-up.md#your-own-swing-up), without ROS: the lab's
swing-ups are registered by name; a swing-up of one's own is named by a registered name,
module:Class or file.py:Class, run by the supervisor and the in-process loop with the same
bits as the same class under another spec; an unknown or broken spec is refused at start
with its reason and live, changing nothing; a swing-up's fault gives 0 V, counted."""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

import pytest

from pendubot_controller.law_registry import SWING_UP_GROUP, LawSpecError, registered
from pendubot_controller.supervisor import Supervisor, SupervisorSettings
from pendubot_controller.swing_up.energy import EnergyStrategy
from pendubot_controller.swing_up.pfl import PflStrategy
from pendubot_controller.swing_up_api import SwingUp, swing_up_class
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.tools import start_graph

pytestmark = pytest.mark.unit

FILE = Path(__file__).resolve().parent / 'laws' / 'user_swing_ups.py'
HANGING = (-math.pi / 2, 0.0, 0.0, 0.0)


def test_the_lab_swing_ups_are_registered_by_name_as_swing_ups() -> None:
    entries = registered(SWING_UP_GROUP)
    assert {'pfl', 'energy'} <= set(entries)
    assert swing_up_class('pfl') is PflStrategy and swing_up_class('energy') is EnergyStrategy
    assert issubclass(PflStrategy, SwingUp) and issubclass(EnergyStrategy, SwingUp)


def digest(spec: str, **rig: object) -> str:
    config = LoopConfig(duration=6.0, supervisor=SupervisorSettings(swing_up_method=spec))
    return simulate(config.with_changes(**rig)).digest()


def test_every_spec_form_of_the_same_class_gives_the_same_bits() -> None:
    assert digest('pfl') == digest('pendubot_controller.swing_up.pfl:PflStrategy')
    assert digest('energy') == digest('pendubot_controller.swing_up.energy:EnergyStrategy')
    assert digest(f'{FILE}:Throw') == digest(f'{FILE}:CountingThrow')


def test_a_file_swing_up_swings_the_ideal_rig_up_in_process_as_the_thesis_throw() -> None:
    own = simulate(LoopConfig(duration=3.0, supervisor=SupervisorSettings(
        swing_up_method=f'{FILE}:Throw')))
    assert own.catch_time() == pytest.approx(0.60, abs=0.02)
    assert own.catch_time() == simulate(LoopConfig(duration=3.0)).catch_time()
    assert abs(own.x[-1, 0] + own.x[-1, 2] - math.pi / 2) < 0.1  # balanced upright


def test_the_supervisor_calls_the_swing_ups_start_and_settle() -> None:
    sup = Supervisor(SupervisorSettings(swing_up_method=f'{FILE}:CountingThrow',
                                        swing_up_timeout=0.5))
    swing = sup.swing_up
    sup.update(0.0, HANGING)
    assert sup.phase == 'swing_up'
    for k in range(1, 300):  # held hanging: never caught, so a timeout and a settle
        sup.update(k * 0.002, HANGING)
    assert swing.settles == 1 and sup.phase == 'settle' and sup.timeouts == 1


@pytest.mark.parametrize(('spec', 'reason'), [
    ('pump', "unknown name 'pump' in pendubot_controller.swing_ups \\(registered: "),
    (f'{FILE}:NotASwingUp', 'names NotASwingUp, not a subclass of '
                            'pendubot_controller.swing_up_api.SwingUp'),
    (f'{FILE}:Missing', "has no attribute 'Missing'"),
    ('no/such/file.py:Throw', 'no such file'),
    (f'{FILE}:BrokenSwingUp', 'does not construct: RuntimeError: cannot build'),
])
def test_an_unknown_or_broken_swing_up_is_refused_at_start_with_its_reason(
        spec: str, reason: str) -> None:
    with pytest.raises(LawSpecError, match=reason):
        Supervisor(SupervisorSettings(swing_up_method=spec))


def test_an_abstract_swing_up_is_refused_naming_what_it_lacks(tmp_path: Path) -> None:
    path = tmp_path / 'lazy.py'
    path.write_text('from pendubot_controller.swing_up_api import SwingUp\n\n'
                    'class Lazy(SwingUp):\n    pass\n', encoding='utf-8')
    with pytest.raises(LawSpecError, match='Lazy does not write voltage'):
        SupervisorSettings(swing_up_method=f'{path}:Lazy')


def test_a_live_change_to_a_broken_swing_up_changes_nothing_and_a_good_one_is_taken() -> None:
    sup = Supervisor()
    before = sup.settings
    for spec in ('pump', f'{FILE}:BrokenSwingUp'):
        with pytest.raises(ValueError, match='pump|cannot build'):
            sup.configure(swing_up_method=spec)
        assert sup.settings is before and sup.swing_up.__class__ is PflStrategy
    sup.configure(swing_up_method=f'{FILE}:Throw')
    assert type(sup.swing_up).__name__ == 'Throw'
    assert sup.swing_up.q1_ref == sup.gains.q_ref[0]
    sup.configure(swing_up_method='pfl')  # back: the one built at the start
    assert isinstance(sup.swing_up, PflStrategy)


def test_a_swing_up_that_gives_nan_gets_0_v_counted_and_the_loop_goes_on() -> None:
    sup = Supervisor(SupervisorSettings(swing_up_method=f'{FILE}:NanSwingUp'))
    voltages = [sup.update(k * 0.002, HANGING).voltage for k in range(20)]
    assert voltages[:10] == [0.5] * 10 and voltages[10:] == [0.0] * 10
    assert sup.swing_up_faults == 10
    assert 'NanSwingUp' in sup.last_swing_up_fault and 'nan' in sup.last_swing_up_fault


def test_the_interface_defaults_settle_the_arm_and_catch_in_the_angle_window() -> None:
    settings = SupervisorSettings()
    sup = Supervisor(replace(settings, swing_up_method=f'{FILE}:Throw'))
    swing = sup.swing_up
    q1_ref = sup.gains.q_ref[0]
    assert swing.in_catch_window((q1_ref + 0.2, 0.0, math.pi / 2 - q1_ref, 0.0))
    assert not swing.in_catch_window((q1_ref + 0.4, 0.0, math.pi / 2 - q1_ref - 0.4, 0.0))
    assert swing.ready_to_swing(HANGING) and not swing.ready_to_swing((-1.2, 0, 0, 0))
    assert swing.capture(0.0) is None
    swing.begin_settle()
    pushed = (-math.pi / 2 + 0.3, 0.0, -0.3, 0.0)  # link 1 off to one side: pulled back
    assert swing.settle_voltage(pushed, 0.0) < swing.settle_voltage(HANGING, 0.0)


def test_the_starter_refuses_a_swing_up_that_does_not_build(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        start_graph.parse_args(['--swing-up', f'{FILE}:BrokenSwingUp'])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert '--swing-up' in err and 'cannot build' in err and err.count('\n') == 1
    args, _ = start_graph.parse_args(['--swing-up', f'{FILE}:Throw', '--clock', 'lockstep'])
    assert start_graph.graph_options(args, []).node_params['pendubot_controller'] == {
        'swing_up_method': f'{FILE}:Throw'}
