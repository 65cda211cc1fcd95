"""The training example runs: a few hundred steps of SAC on the lab write a policy file the
law runs, a learning curve and the model. Skipped, with the reason, where stable-baselines3
(and torch, an optional install) are not installed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from pendubot_controller.policy_law import Policy

pytestmark = pytest.mark.graph  # SB3 or torch start a subprocess

TRAIN_SAC = Path(__file__).resolve().parents[1] / 'examples' / 'pendubot_learning' / 'train_sac.py'


def test_a_short_training_writes_a_policy_the_law_runs(tmp_path: Path) -> None:
    pytest.importorskip('stable_baselines3', reason='stable-baselines3 and torch are an '
                        'optional install (examples/pendubot_learning/README.md)')
    spec = importlib.util.spec_from_file_location('train_sac', TRAIN_SAC)
    assert spec is not None and spec.loader is not None
    train_sac = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train_sac)
    assert train_sac.main(['--steps', '300', '--seed', '1', '--output', str(tmp_path)]) == 0
    policy = Policy(tmp_path / 'policy.npz')
    assert policy.hold_samples == train_sac.FRAME_SKIP
    assert policy.metadata['seed'] == 1
    rows = (tmp_path / 'learning_curve.csv').read_text().splitlines()
    assert rows[0] == 'steps,shaped_return,length,env_return' and len(rows) > 1
    assert (tmp_path / 'learning_curve.png').stat().st_size > 0
    assert (tmp_path / 'model.zip').is_file()
