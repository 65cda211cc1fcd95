"""`PendubotLab-v0`: the lab's rig as a Gymnasium environment.

It runs the in-process loop (`pendubot_lab.loop.closed_loop.LoopRun`: the lockstep graph's
bit-identical twin) with the policy in the controller's place:

- ``task='balance'``: the lab's thesis (pfl) swing-up runs from hanging until its catch;
  the episode starts at the sample after the catch, and the policy is the balance law
  (`ActionLaw`): the supervisor adds the disturbance to its output and watches for a fall.
- ``task='swing_up'``: the episode starts hanging; the policy is the whole controller
  (`ActionController`), the disturbance is added at every sample.

Observation, float64 (9,): the observer's estimate (q1, q1dot, q2, q2dot) [rad, rad/s],
the error to the target (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot) with the angles wrapped
(in the balance task the error the supervisor hands its balance law), and the previous
action [V] (0 V at the start of a swing-up, the catch sample's holding voltage u_e at the
start of a balance): what the lab's controller sees. Entries 4-8 are what a balance law
knows (its error and its own last output), so a policy of those runs as a law
(`pendubot_controller.policy_law`) with the same bits.

Action: the voltage [V], Box(-10, 10, (1,)) of float64 (a float32 action is rounded to
float32 first), held for ``frame_skip`` samples.

Reward of a step: minus the mean over its samples of the quadratic cost
``e' Q e + R u^2`` on the true state's error to the target (`REWARD_Q`, `REWARD_R`, u the
action); on the step that terminates, also minus `FALL_COST` for each step left until the
truncation (a fall costs more than any balance to the end, offset or not). Termination:
the supervisor's fall detection (balance task) or a state that is no longer finite;
truncation: ``duration`` [s] of episode.

Seeding: ``reset(seed=s)`` runs ensemble member s (`pendubot_lab.loop.ensemble.perturbed`:
its start and encoder zeros within a count) and draws the disturbance from
``disturbance_range`` with the seed; the same seed and the same actions give the same bits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
import math
from typing import Any, cast

import gymnasium as gym
import numpy as np

from pendubot_controller.supervisor import Supervisor, SupervisorSettings
from pendubot_lab.learning.action_law import (
    ACTION_CONTROLLER,
    ACTION_LAW,
    ActionController,
    ActionLaw,
)
from pendubot_lab.loop.closed_loop import LoopConfig, LoopRun
from pendubot_lab.loop.ensemble import perturbed
from pendubot_model.model import THESIS_TARGET_Q1, upright_equilibrium, wrap_angle
from pendubot_model.run_defaults import SAMPLE_RATE_HZ
from pendubot_sim.effects import RIG_DEFAULTS

TASKS = ('balance', 'swing_up')
#: Weights of the quadratic cost on the error (q1, q1dot, q2, q2dot) and on the action.
REWARD_Q = (1.0, 0.01, 1.0, 0.01)
REWARD_R = 0.01
#: Cost of each step left in the episode when the arm falls (or the state leaves the
#: reals): above the cost of an upright arm however far from the target.
FALL_COST = 10.0
#: [s] the balance task's swing-up must catch within this, or reset fails.
CATCH_WITHIN = 10.0
#: [V] the action's bounds (the amplifier saturates at its voltage limit).
ACTION_LIMIT = 10.0


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                         np.integer)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return number


class PendubotLabEnv(gym.Env):
    """The lab's rig as an environment (module docstring).

    task: 'balance' or 'swing_up'; target_q1: balance target [rad] (link 2 upright);
    disturbance: d [V] added to the policy's output, or disturbance_range (low, high) [V]
    to draw d from per episode; plant: rig effects by their `RigSettings` names (as
    ``--plant`` takes them), e.g. ``{'viscous': (0.02, 0.0), 'delay_samples': 1}``;
    duration: episode length [s]; rate_hz: sample rate [Hz]; frame_skip: samples per step.
    A bad keyword or value raises ValueError naming it.
    """

    metadata: dict[str, Any] = {'render_modes': []}

    def __init__(self, task: str = 'balance', target_q1: float = THESIS_TARGET_Q1,
                 disturbance: float = 0.0,
                 disturbance_range: tuple[float, float] | None = None,
                 plant: Mapping[str, object] | None = None, duration: float = 10.0,
                 rate_hz: float = SAMPLE_RATE_HZ, frame_skip: int = 1,
                 render_mode: str | None = None, **unknown: object) -> None:
        if unknown:
            raise ValueError(f'unknown keyword(s) {sorted(unknown)} of PendubotLab-v0; known: '
                             'task, target_q1, disturbance, disturbance_range, plant, '
                             'duration, rate_hz, frame_skip')
        if task not in TASKS:
            raise ValueError(f'task must be one of {TASKS}, got {task!r}')
        if render_mode is not None:
            raise ValueError(f'render_mode {render_mode!r}: the environment does not render')
        self.task = task
        self.target_q1 = _number('target_q1', target_q1)
        self.disturbance = _number('disturbance', disturbance)
        if disturbance_range is not None:
            low, high = (_number('disturbance_range', v) for v in disturbance_range)
            if low > high:
                raise ValueError(f'disturbance_range {disturbance_range!r}: low > high')
            disturbance_range = (low, high)
        self.disturbance_range = disturbance_range
        self.duration = _number('duration', duration)
        if self.duration <= 0.0:
            raise ValueError(f'duration must be > 0 s, got {duration!r}')
        if isinstance(frame_skip, bool) or not isinstance(frame_skip, int) or frame_skip < 1:
            raise ValueError(f'frame_skip must be an integer >= 1, got {frame_skip!r}')
        self.frame_skip = frame_skip
        effects = dict(plant or {})
        unknown_effects = sorted(set(effects) - set(RIG_DEFAULTS))
        if unknown_effects:
            raise ValueError(f'unknown plant effect(s) {unknown_effects}; known: '
                             f'{sorted(RIG_DEFAULTS)}')
        settings = SupervisorSettings(
            integrator_mode=ACTION_LAW, target_q1=self.target_q1, swing_up_method='pfl',
            gain_source='thesis' if self.target_q1 == THESIS_TARGET_Q1 else 'model')
        self._base = LoopConfig(duration=self.duration + CATCH_WITHIN, rate_hz=rate_hz,
                                supervisor=settings).with_changes(**effects)
        self._base.true_rig()  # a plant effect out of its range: ValueError now
        self._target = (self.target_q1, upright_equilibrium(self.target_q1).q2)
        self.action_space = gym.spaces.Box(-ACTION_LIMIT, ACTION_LIMIT, (1,), np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (9,), np.float64)
        self.run: LoopRun | None = None

    # ------------------------------------------------------------------------ episodes
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        member = seed if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        d = self.disturbance
        if self.disturbance_range is not None:
            d = float(self.np_random.uniform(*self.disturbance_range))
        config = perturbed(self._base, member)
        balance = self.task == 'balance'
        settings = replace(config.supervisor, disturbance_voltage=d,
                           disturbance_in_swing_up=not balance)
        config = replace(config, supervisor=settings,
                         controller=None if balance else ACTION_CONTROLLER)
        run = self.run = LoopRun(config)
        controller = run.controller
        self._controller: Any = controller
        if balance:
            while self._controller.phase != 'balance':
                if run.k * run.dt > CATCH_WITHIN:
                    raise RuntimeError(f'member {member}: the swing-up did not catch within '
                                       f'{CATCH_WITHIN} s')
                run.sample()
        #: What holds the action: the balance law (the catch's, for the whole episode) or
        #: the whole controller.
        self._holder: ActionLaw | ActionController = (
            cast(ActionLaw, controller.law) if isinstance(controller, Supervisor)
            else cast(ActionController, controller.controller))
        self._previous = self._holder.action
        self._start_k = run.k
        self._end_k = run.k + int(round(self.duration / run.dt))
        self._pending = run.observe()
        return self._observation(), {'member': member, 'disturbance': d,
                                     't': self._pending[0]}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        run = self.run
        if run is None:
            raise RuntimeError('call reset() before step()')
        u = self._action(action)
        self._holder.action = u
        command, observe, cost_of, end_k = run.command, run.observe, self._cost, self._end_k
        balance = self.task == 'balance'
        supervisor = self._controller
        cost, samples, terminated = 0.0, 0, False
        t, x, y, xhat = self._pending
        for _ in range(self.frame_skip):
            command(t, xhat)
            samples += 1
            t, x, y, xhat = observe()
            cost += cost_of(x, u)
            if (not math.isfinite(x[0] + x[1] + x[2] + x[3])
                    or (balance and supervisor.phase != 'balance')):
                terminated = True
                break
            if run.k >= end_k:
                break
        self._pending = t, x, y, xhat
        self._previous = u
        reward = -cost / samples
        if terminated:
            reward -= FALL_COST * math.ceil((end_k - run.k) / self.frame_skip)
        truncated = not terminated and run.k >= end_k
        return self._observation(), reward, terminated, truncated, {'t': t}

    # ------------------------------------------------------------------------ helpers
    @staticmethod
    def _action(action: Any) -> float:
        if type(action) is np.ndarray and action.shape == (1,):
            u = float(action[0])
        else:
            a = np.asarray(action, dtype=float)
            if a.shape not in ((1,), ()):
                raise ValueError('the action must be one voltage, shape (1,); got shape '
                                 f'{a.shape}')
            u = float(a.reshape(-1)[0])
        if not math.isfinite(u):
            raise ValueError(f'the action must be a finite voltage, got {u!r}')
        return u

    def _error(self, x: tuple[float, float, float, float]) -> tuple[float, float, float,
                                                                      float]:
        return (wrap_angle(x[0] - self._target[0]), x[1], wrap_angle(x[2] - self._target[1]),
                x[3])

    def _cost(self, x: tuple[float, float, float, float], u: float) -> float:
        e = self._error(x)
        q = REWARD_Q
        return (q[0] * e[0] * e[0] + q[1] * e[1] * e[1] + q[2] * e[2] * e[2]
                + q[3] * e[3] * e[3] + REWARD_R * u * u)

    def _observation(self) -> np.ndarray:
        xhat = self._pending[3]
        e = (self._controller.balance_error(xhat) if self.task == 'balance'
             else self._error(xhat))
        return np.array((*xhat, *e, self._previous), dtype=np.float64)
