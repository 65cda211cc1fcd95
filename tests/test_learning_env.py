"""PendubotLab-v0: the lab's rig as a Gymnasium environment, on the in-process loop."""

from __future__ import annotations

from dataclasses import replace
import math

import gymnasium as gym
from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest
import scipy.linalg

from pendubot_controller.gains import linearised_at
from pendubot_lab.learning import ENV_ID
from pendubot_lab.learning.env import FALL_COST, PendubotLabEnv
from pendubot_lab.loop.closed_loop import simulate
from pendubot_model.model import THESIS_TARGET_Q1

pytestmark = pytest.mark.unit


def lqr_gain(q1_ref: float = THESIS_TARGET_Q1) -> np.ndarray:
    """A hand-written LQR at the target, from the nominal linearisation."""
    A, B = linearised_at(q1_ref)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    Q, R = np.diag([10.0, 0.1, 10.0, 0.1]), np.array([[0.1]])
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return (np.linalg.solve(R, B.T @ P)).reshape(4)


def run_episode(env: gym.Env, seed: int, policy, steps: int | None = None):
    obs, info = env.reset(seed=seed)
    observations, actions, rewards = [obs], [], []
    done = False
    while not done and (steps is None or len(actions) < steps):
        action = np.array([policy(obs)], dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(reward)
        done = terminated or truncated
    return np.array(observations), actions, rewards, terminated, truncated


def test_gymnasium_builds_it_by_name_and_its_checker_passes() -> None:
    env = gym.make(ENV_ID, task='balance', duration=1.0)
    assert isinstance(env.unwrapped, PendubotLabEnv)
    assert env.action_space.shape == (1,) and env.action_space.high[0] == 10.0
    check_env(env.unwrapped, skip_render_check=True)
    check_env(gym.make(ENV_ID, task='swing_up', duration=1.0).unwrapped, skip_render_check=True)


def test_the_same_seed_and_actions_give_the_same_bits_and_another_seed_another_start() -> None:
    K = lqr_gain()

    def policy(obs: np.ndarray) -> float:
        return float(-K @ obs[4:8] + 0.53)

    env = gym.make(ENV_ID, task='balance', disturbance_range=(-2.0, 0.0), duration=1.0)
    a = run_episode(env, 7, policy)
    b = run_episode(env, 7, policy)
    assert np.array_equal(a[0], b[0]) and a[2] == b[2]
    c = run_episode(env, 8, policy, steps=1)
    assert not np.array_equal(a[0][0], c[0][0])


def test_the_observation_is_the_observers_estimate_of_the_in_process_run() -> None:
    env = PendubotLabEnv(task='balance', disturbance=-1.6, duration=0.5)
    K = lqr_gain()
    obs, _ = env.reset(seed=3)
    config, k0 = env.run.config, env.run.k
    observations, actions = [obs], []
    for _ in range(200):
        u = float(-K @ obs[4:8] + 0.53)
        actions.append(u)
        obs, *_ = env.step(np.array([u]))
        observations.append(obs)

    def replay(k: int, supervisor) -> None:
        if k >= k0 and k - k0 < len(actions):
            supervisor.law.action = actions[k - k0]

    trajectory = simulate(replace(config, duration=(k0 + 200) * env.run.dt), on_sample=replay)
    xhat = trajectory.xhat[k0:k0 + 201]
    assert np.array_equal(np.array(observations)[:, :4], xhat)
    assert np.array_equal(np.array(observations)[1:, 8], trajectory.u_law[k0:k0 + 200])


def test_a_hand_written_lqr_fed_the_observation_balances_the_balance_task() -> None:
    env = gym.make(ENV_ID, task='balance', duration=10.0)
    K = lqr_gain()
    for seed in (0, 1, 2):
        observations, _, _, terminated, truncated = run_episode(
            env, seed, lambda obs: float(-K @ obs[4:8] + 0.53))
        assert truncated and not terminated
        assert len(observations) == 5001
        assert abs(math.degrees(observations[-1, 4])) < 1.0  # q1 near the target


def test_a_fall_terminates_the_episode_with_the_penalty() -> None:
    env = gym.make(ENV_ID, task='balance', duration=10.0)
    _, actions, rewards, terminated, truncated = run_episode(env, 0, lambda obs: 0.0)
    assert terminated and not truncated
    assert len(actions) < 5000
    assert rewards[-1] < -FALL_COST * (5000 - len(actions))  # the steps it did not balance


def test_the_swing_up_task_starts_hanging_and_runs_to_its_duration() -> None:
    env = gym.make(ENV_ID, task='swing_up', duration=0.5, disturbance=-1.6)
    obs, info = env.reset(seed=0)
    assert obs[0] == pytest.approx(-math.pi / 2) and obs[2] == pytest.approx(0.0)
    _, actions, _, terminated, truncated = run_episode(env, 0, lambda obs: 1.0)
    assert truncated and not terminated and len(actions) == 250


@pytest.mark.parametrize('keywords, match', [
    ({'tasks': 'balance'}, 'unknown keyword'),
    ({'task': 'juggle'}, 'task must be one of'),
    ({'plant': {'viscosity': (0.1, 0.0)}}, 'unknown plant effect'),
    ({'plant': {'delay_samples': -1}}, 'delay_samples'),
    ({'duration': 0.0}, 'duration must be > 0'),
    ({'duration': -1.0}, 'duration must be > 0'),
    ({'frame_skip': 0}, 'frame_skip'),
    ({'disturbance': math.nan}, 'disturbance must be finite'),
    ({'disturbance_range': (1.0, -1.0)}, 'low > high'),
])
def test_a_bad_keyword_is_refused_naming_it(keywords: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PendubotLabEnv(**keywords)


@pytest.mark.parametrize('action, match', [
    (np.array([math.nan]), 'finite voltage'),
    (np.array([1.0, 2.0]), r'shape \(1,\)'),
    (np.zeros((1, 1)), r'shape \(1,\)'),
])
def test_a_bad_action_is_refused_and_changes_nothing(action: np.ndarray, match: str) -> None:
    env = PendubotLabEnv(duration=1.0)
    env.reset(seed=0)
    k = env.run.k
    with pytest.raises(ValueError, match=match):
        env.step(action)
    assert env.run.k == k


def test_frame_skip_holds_the_action_over_its_samples() -> None:
    env = PendubotLabEnv(duration=1.0, frame_skip=5)
    env.reset(seed=0)
    k = env.run.k
    env.step(np.array([0.5]))
    assert env.run.k == k + 5
