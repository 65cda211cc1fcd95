"""Learning benchmark: what a step of `PendubotLab-v0` costs beside a sample of the loop.

In one run, interleaved ``--repeats`` times: the CPU time per sample of the in-process loop
(`simulate`, the thesis run: thesis swing-up, conditional law, -1.6 V) and per
``env.step`` of the balance task under -1.6 V (``gymnasium.make``'s wrappers included,
frame_skip 1), the policy a linear law whose own arithmetic is not timed. The figure is
their ratio, as the median of the repeats' ratios (goal: at most 1.5).

    scripts/bench.py learning [--repeats N] [--seconds S]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

from pendubot_controller.gains import thesis_gains
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.learning import ENV_ID
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE

HELP = 'a step of the Gymnasium environment beside a sample of the in-process loop'
GOAL_RATIO = 1.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--seconds', type=float,
                        help='simulated seconds of each timing (default 20, quick 4)')


def loop_cpu_per_sample(seconds: float) -> float:
    """[s] CPU time per sample of the thesis run of ``seconds``."""
    settings = SupervisorSettings(integrator_mode='conditional',
                                  disturbance_voltage=THESIS_DISTURBANCE)  # mu 0.25
    config = LoopConfig(duration=seconds, supervisor=settings)
    start = time.process_time()
    trajectory = simulate(config)
    return (time.process_time() - start) / len(trajectory.t)


def env_cpu_per_step(seconds: float) -> float:
    """[s] CPU time per step of the balance task of ``seconds`` under the thesis
    disturbance, a linear policy (not timed)."""
    gains = thesis_gains()
    K, u_e = np.asarray(gains.K, dtype=float), float(gains.u_e)
    env = gym.make(ENV_ID, task='balance', disturbance=THESIS_DISTURBANCE, duration=seconds)
    obs, _ = env.reset(seed=1)
    spent, steps, done = 0.0, 0, False
    clock = time.process_time
    while not done:
        action = np.array([u_e - float(K @ obs[4:8])])
        start = clock()
        obs, _, terminated, truncated, _ = env.step(action)
        spent += clock() - start
        steps += 1
        done = terminated or truncated
    return spent / steps


def run(args: argparse.Namespace) -> dict[str, Any]:
    seconds = args.seconds or (4.0 if args.quick else 20.0)
    repeats = args.repeats or (1 if args.quick else 5)
    loop_cpu_per_sample(0.5)  # warm-up
    env_cpu_per_step(0.5)
    loops, envs = [], []
    for _ in range(repeats):
        loops.append(loop_cpu_per_sample(seconds))
        envs.append(env_cpu_per_step(seconds))
    ratios = [e / s for e, s in zip(envs, loops, strict=True)]
    ratio = statistics.median(ratios)
    rows = [{'what': 'in-process loop sample', 'us': statistics.median(loops) * 1e6,
             'per_s': 1.0 / statistics.median(loops), 'ratio': 1.0},
            {'what': 'env.step (balance)', 'us': statistics.median(envs) * 1e6,
             'per_s': 1.0 / statistics.median(envs), 'ratio': ratio}]
    return {'columns': [('what', 'timed'), ('us', 'CPU us'), ('per_s', 'per CPU s'),
                        ('ratio', 'x loop sample')],
            'rows': rows,
            'config': {'seconds': seconds, 'repeats': repeats, 'quick': args.quick,
                       'ratios': ratios, 'goal_ratio': GOAL_RATIO},
            'notes': [f"ratio per repeat: {', '.join(f'{r:.2f}' for r in ratios)}; median "
                      f"{ratio:.2f} (goal <= {GOAL_RATIO}: "
                      f"{'met' if ratio <= GOAL_RATIO else 'NOT met'})"]}
