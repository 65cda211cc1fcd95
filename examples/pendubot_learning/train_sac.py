"""Train a balance policy for the Pendubot lab with SAC, export it as a policy file.

    .venv/bin/python examples/pendubot_learning/train_sac.py --steps 60000 --seed 0 \
        --output out/sac_balance

trains on ``PendubotLab-v0`` (task 'balance', the disturbance drawn per episode from
`DISTURBANCE_RANGE`, the effects `EFFECTS`), with the policy's input the observation's
entries 4-8 (the balance error and the previous action, scaled by `INPUT_SCALE`), so
that the exported file runs as the lab's law ``policy`` (and as ``sac_balance`` once copied
over the shipped one). It writes, in ``--output``: ``policy.npz`` (with the seed and this
command inside), ``learning_curve.png`` and ``learning_curve.csv`` (episode return against
environment steps) and ``model.zip`` (the SB3 model). Needs stable-baselines3 and torch
(README.md beside this file).
"""

from __future__ import annotations

import argparse
import csv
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
#: The policy input (e1, e2, e3, e4, u_prev) is divided by these.
INPUT_SCALE = np.array([0.1, 1.0, 0.1, 1.0, 3.0])


class LawInput(gym.ObservationWrapper):
    """The observation's entries 4-8 (what a balance law knows), scaled by INPUT_SCALE."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float64)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return observation[4:9] / INPUT_SCALE


def make_env(seed: int) -> gym.Env:
    env = gym.make('PendubotLab-v0', task='balance', disturbance_range=DISTURBANCE_RANGE,
                   plant=EFFECTS, duration=EPISODE)
    env = gym.wrappers.RecordEpisodeStatistics(LawInput(env))
    env.reset(seed=seed)
    return env


def export(model, path: Path, seed: int, command: str) -> None:
    """The SAC actor's deterministic action, 10 tanh(mu(latent(x))), as a policy file."""
    actor = model.policy.actor
    linear = [m for m in actor.latent_pi if hasattr(m, 'weight')] + [actor.mu]
    layers = [(m.weight.detach().cpu().numpy().astype(float),
               m.bias.detach().cpu().numpy().astype(float)) for m in linear]
    save_policy(path, layers, activation='relu', input_scale=INPUT_SCALE, action_scale=10.0,
                squash=True, seed=seed, command=command, algorithm='SAC (stable-baselines3)')


def plot(rows: list[tuple[int, float]], path: Path) -> None:
    steps = np.array([r[0] for r in rows])
    returns = np.array([r[1] for r in rows])
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.plot(steps, returns, '.', alpha=0.3, label='episode')
    if len(returns) >= 10:
        window = 10
        smooth = np.convolve(returns, np.ones(window) / window, mode='valid')
        ax.plot(steps[window - 1:], smooth, label=f'mean of {window}')
    ax.set_xlabel('environment steps (samples of 2 ms)')
    ax.set_ylabel('episode return')
    ax.set_title(f'SAC on PendubotLab-v0 (balance, d in {DISTURBANCE_RANGE} V)')
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=60000, help='environment steps')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--output', type=Path, default=Path('out/sac_balance'))
    args = parser.parse_args(argv)
    try:
        from stable_baselines3 import SAC
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError:
        print('train_sac: needs stable-baselines3 and torch; see '
              'examples/pendubot_learning/README.md', file=sys.stderr)
        return 2
    args.output.mkdir(parents=True, exist_ok=True)
    rows: list[tuple[int, float]] = []
    start = time.monotonic()

    class Progress(BaseCallback):
        def _on_step(self) -> bool:
            for info in self.locals.get('infos', []):
                if 'episode' in info:
                    rows.append((self.num_timesteps, float(info['episode']['r'])))
            if self.num_timesteps % 2000 == 0:
                last = np.mean([r for _, r in rows[-10:]]) if rows else float('nan')
                print(f'\r[train] {self.num_timesteps}/{args.steps} steps, '
                      f'{time.monotonic() - start:.0f} s, mean return of the last 10 '
                      f'episodes {last:.1f}', end='', flush=True)
            return True

    env = make_env(args.seed)
    model = SAC('MlpPolicy', env, seed=args.seed, learning_starts=2000, batch_size=256,
                gamma=0.995, policy_kwargs={'net_arch': {'pi': [32, 32], 'qf': [128, 128]}},
                verbose=0)
    model.learn(total_timesteps=args.steps, callback=Progress())
    print()
    command = shlex.join([Path(sys.executable).name, *sys.argv])
    export(model, args.output / 'policy.npz', args.seed, command)
    model.save(args.output / 'model.zip')
    with open(args.output / 'learning_curve.csv', 'w', newline='') as f:
        csv.writer(f).writerows([('steps', 'return'), *rows])
    plot(rows, args.output / 'learning_curve.png')
    print(f'[train] {args.steps} steps in {time.monotonic() - start:.0f} s; wrote '
          f'{args.output / "policy.npz"}, learning_curve.png, learning_curve.csv, model.zip')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
