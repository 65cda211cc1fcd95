"""PendubotLab-v0 in gymnasium's vector environments: two worker processes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from pendubot_lab.learning import ENV_ID

pytestmark = pytest.mark.graph


def make() -> gym.Env:
    import pendubot_lab.learning  # noqa: F401 - registers the environment in the worker
    return gym.make(ENV_ID, task='balance', duration=0.2)


def test_two_async_workers_step_their_own_members_as_one_process_would() -> None:
    envs = gym.vector.AsyncVectorEnv([make, make])
    try:
        obs, info = envs.reset(seed=[4, 5])
        assert obs.shape == (2, 9)
        for _ in range(20):
            obs, reward, terminated, truncated, info = envs.step(np.full((2, 1), 0.53))
        assert obs.shape == (2, 9) and reward.shape == (2,)
    finally:
        envs.close()
    single = gym.make(ENV_ID, task='balance', duration=0.2)
    for i, seed in enumerate((4, 5)):
        first, _ = single.reset(seed=seed)
        for _ in range(20):
            last, *_ = single.step(np.array([0.53]))
        assert np.array_equal(last, obs[i])
