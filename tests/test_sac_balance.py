"""The law ``sac_balance``: the shipped SAC policy balances in the in-process loop under the
thesis disturbance, nearer the target than the linear law, and its file says how it was
made."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pendubot_controller.law_api import law_parameters
from pendubot_controller.policy_law import SAC_BALANCE_FILE, Policy
from pendubot_controller.supervisor import PHASES, SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import perturbed
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE
from pendubot_model.model import THESIS_TARGET_Q1

pytestmark = pytest.mark.unit


def test_the_shipped_policy_file_says_how_it_was_made() -> None:
    policy = Policy(SAC_BALANCE_FILE)
    assert str(policy.metadata['algorithm']).startswith('SAC')
    assert 'seed' in policy.metadata
    assert 'examples/pendubot_learning/train_sac.py' in str(policy.metadata['command'])
    assert policy.hold_samples == 5  # trained with frame_skip 5
    assert law_parameters('sac_balance') == ()


def q1_offset_deg(law: str, member: int) -> float:
    """Median q1 - target [deg] over the last 5 s of a 20 s run of ``law`` under the thesis
    disturbance, after checking that it caught and then balanced throughout."""
    run = simulate(perturbed(LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode=law, disturbance_voltage=THESIS_DISTURBANCE)), member))
    catch = run.catch_time()
    assert catch is not None and catch < 1.0
    balance = run.phase == PHASES.index('balance')
    assert balance[run.t > catch + 0.01].all(), f'{law}, member {member}: fell'
    return math.degrees(float(np.median(run.x[run.t > 15.0, 0])) - THESIS_TARGET_Q1)


def test_sac_balance_balances_under_the_thesis_disturbance_nearer_than_the_linear_law() -> None:
    linear = q1_offset_deg('none', 0)
    assert abs(linear) > 30.0  # the linear law's offset under -1.6 V: about 41 deg
    offsets = [q1_offset_deg('sac_balance', member) for member in range(3)]
    assert max(abs(e) for e in offsets) < abs(linear) / 4, offsets
