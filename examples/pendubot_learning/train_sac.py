"""Train a balance policy for the Pendubot lab with SAC, export it as a policy file.

    .venv/bin/python examples/pendubot_learning/train_sac.py --steps 60000 --seed 0 \
        --output out/sac_balance

trains on ``PendubotLab-v0`` (task 'balance', the disturbance drawn per episode from
`DISTURBANCE_RANGE`, the effects `EFFECTS`), with the policy's input the observation's
entries 4-8 (the balance error and the previous action, scaled by `INPUT_SCALE`), so
that the exported file runs as the lab's law ``policy`` (and as ``sac_balance`` once copied
over the shipped one). It trains on a shaped reward (`TrainingReward`: at least 0.5 for each step
upright, more the nearer the target), not on the environment's own: with the environment's cost
and fall penalty the critic's values run to the thousands and SAC does not learn to balance
within 34,000 steps. It writes, in ``--output``: ``policy.npz`` (with the seed and this
command inside), ``learning_curve.png`` and ``learning_curve.csv`` (per episode: the time
it stayed up and the environment's own return, against environment steps) and
``model.zip`` (the SB3 model). Needs stable-baselines3 and torch
(README.md beside this file).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
import shlex
import sys
import time

import gymnasium as gym
from matplotlib.figure import Figure
import numpy as np

from pendubot_controller.policy_law import save_policy
import pendubot_lab.learning  # noqa: F401 - registers PendubotLab-v0

#: [V] the per-episode disturbance (the thesis's -1.6 V inside it).
DISTURBANCE_RANGE = (-2.0, 0.5)
#: The rig effects it trains with (as RigSettings names): a little torque noise.
EFFECTS = {'torque_noise': 0.02}
#: [s] episode length.
EPISODE = 4.0
#: Samples each action is held for (the policy acts at 100 Hz; its file holds each output
#: as long, so the law acts as it was trained).
FRAME_SKIP = 5
#: The policy input (e1, e2, e3, e4, u_prev) is divided by these.
INPUT_SCALE = np.array([0.1, 1.0, 0.1, 1.0, 3.0])


#: The shaped reward's weights on the balance error (e1, e2, e3, e4) and on the action's
#: change [V] from the previous sample's.
TRAIN_Q = np.array([4.0, 0.02, 4.0, 0.02])
TRAIN_R = 0.01


class TrainingReward(gym.Wrapper):
    """Reward 0.5 + 0.5 exp(-c) per step, c = e' TRAIN_Q e + TRAIN_R (u - u_prev)^2, e the
    balance error the law sees (observation 4-7 before `LawInput`), u the action: every
    step up earns at least 0.5, however far from the target (a linear law under -1.6 V sits
    0.7 rad off), more the closer; a fall ends the episode and with it the rewards.
    ``info['env_reward']`` keeps the environment's own reward."""

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._previous = float(observation[8])
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        e = observation[4:8]
        u = float(observation[8])
        cost = float(e @ (TRAIN_Q * e)) + TRAIN_R * (u - self._previous) ** 2
        self._previous = u
        info['env_reward'] = reward
        return observation, 0.5 + 0.5 * math.exp(-cost), terminated, truncated, info


class EnvReturn(gym.Wrapper):
    """Sums ``info['env_reward']`` over an episode into ``info['env_return']`` at its end."""

    def reset(self, **kwargs):
        self._total = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self._total += info['env_reward']
        if terminated or truncated:
            info['env_return'] = self._total
        return observation, reward, terminated, truncated, info


class LawInput(gym.ObservationWrapper):
    """The observation's entries 4-8 (what a balance law knows), scaled by INPUT_SCALE."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float64)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return observation[4:9] / INPUT_SCALE


def make_env(seed: int) -> gym.Env:
    env = gym.make('PendubotLab-v0', task='balance', disturbance_range=DISTURBANCE_RANGE,
                   plant=EFFECTS, duration=EPISODE, frame_skip=FRAME_SKIP)
    env = EnvReturn(gym.wrappers.RecordEpisodeStatistics(LawInput(TrainingReward(env))))
    env.reset(seed=seed)
    return env


def export(model, path: Path, seed: int, command: str) -> None:
    """The SAC actor's deterministic action, 10 tanh(mu(latent(x))), as a policy file."""
    actor = model.policy.actor
    linear = [m for m in actor.latent_pi if hasattr(m, 'weight')] + [actor.mu]
    layers = [(m.weight.detach().cpu().numpy().astype(float),
               m.bias.detach().cpu().numpy().astype(float)) for m in linear]
    save_policy(path, layers, activation='relu', input_scale=INPUT_SCALE, action_scale=10.0,
                squash=True, hold_samples=FRAME_SKIP, seed=seed, command=command,
                algorithm='SAC (stable-baselines3)')


def plot(rows: list[tuple[int, float, int, float]], step: float, path: Path) -> None:
    """The learning curve: per episode, the time it stayed up and the environment's return."""
    steps = np.array([r[0] for r in rows])
    upright = np.array([r[2] for r in rows]) * step
    returns = np.array([r[3] for r in rows])
    fig = Figure(figsize=(7, 6))
    top, bottom = fig.subplots(2, 1, sharex=True)
    for ax, values, label in ((top, upright, 'time up [s]'),
                              (bottom, returns, 'environment return')):
        ax.plot(steps, values, '.', alpha=0.3, label='episode')
        if len(values) >= 10:
            smooth = np.convolve(values, np.ones(10) / 10, mode='valid')
            ax.plot(steps[9:], smooth, label='mean of 10')
        ax.set_ylabel(label)
        ax.legend()
    bottom.set_yscale('symlog')
    bottom.set_xlabel(f'environment steps ({FRAME_SKIP} samples of 2 ms each)')
    top.set_title(f'SAC on PendubotLab-v0 (balance, {EPISODE:g} s episodes, '
                  f'd in {DISTURBANCE_RANGE} V)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=60000, help='environment steps')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--output', type=Path, default=Path('out/sac_balance'))
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f'--steps must be at least 1, got {args.steps}')
    try:
        from stable_baselines3 import SAC
        from stable_baselines3.common.callbacks import BaseCallback
        import torch
    except ImportError:
        print('train_sac: needs stable-baselines3 and torch; see '
              'examples/pendubot_learning/README.md', file=sys.stderr)
        return 2
    torch.set_num_threads(1)  # small networks: one thread is faster than two fighting
    args.output.mkdir(parents=True, exist_ok=True)
    rows: list[tuple[int, float, int, float]] = []
    start = time.monotonic()

    class Progress(BaseCallback):
        def _on_step(self) -> bool:
            for info in self.locals.get('infos', []):
                if 'episode' in info:
                    rows.append((self.num_timesteps, float(info['episode']['r']),
                                 int(info['episode']['l']), float(info['env_return'])))
            if self.num_timesteps % 2000 == 0:
                last = rows[-10:]
                up = np.mean([r[2] for r in last]) * step if last else float('nan')
                print(f'[train] {self.num_timesteps}/{args.steps} steps, '
                      f'{time.monotonic() - start:.0f} s; the last 10 episodes stayed up '
                      f'{up:.2f} s of {EPISODE:g} s on average', flush=True)
            return True

    env = make_env(args.seed)
    step = FRAME_SKIP / env.unwrapped.run.config.rate_hz  # [s] per environment step
    model = SAC('MlpPolicy', env, seed=args.seed, learning_starts=min(1000, args.steps // 2),
                batch_size=256,
                gamma=0.98, policy_kwargs={'net_arch': {'pi': [32, 32], 'qf': [64, 64]}},
                verbose=0)
    model.learn(total_timesteps=args.steps, callback=Progress())
    seconds = time.monotonic() - start
    command = shlex.join(['python', *sys.argv])
    export(model, args.output / 'policy.npz', args.seed, command)
    model.save(args.output / 'model.zip')
    with open(args.output / 'learning_curve.csv', 'w', newline='') as f:
        csv.writer(f).writerows([('steps', 'shaped_return', 'length', 'env_return'), *rows])
    plot(rows, step, args.output / 'learning_curve.png')
    last = rows[-10:]
    print(f'[train] {args.steps} steps in {seconds:.0f} s; the last 10 episodes: up '
          f'{np.mean([r[2] for r in last]) * step:.2f} s of {EPISODE:g} s, environment return '
          f'{np.mean([r[3] for r in last]):.1f}; wrote {args.output / "policy.npz"}, '
          'learning_curve.png, learning_curve.csv, model.zip')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
