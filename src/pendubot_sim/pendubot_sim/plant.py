"""The simulated arm: state, amplifier, optional hidden torque disturbance, sampling.

`Plant` integrates the model over one sample with the amplifier output held
(zero-order hold, as the D/A card does) and measures the angles with `Encoders`.
Optional rig effects (pendubot_sim.effects: delay, D/A resolution, amplifier lag, torque
noise and pulses) and stick-slip friction (pendubot_sim.friction) act when set; with
none set the plant is the thesis model, integrated exactly as before.
"""

from __future__ import annotations

import math

import numpy as np

from pendubot_model.model import (
    NOMINAL,
    PendubotParams,
    StepFunction,
    rk4_stepper,
    saturate_voltage,
)
from pendubot_sim.effects import (
    NO_EFFECTS,
    DelayLine,
    FirstOrderLag,
    PlantEffects,
    TorqueDisturbances,
    dac_output,
)
from pendubot_sim.encoders import Encoders
from pendubot_sim.friction import stick_slip_substep


def rk4_substeps(dt: float) -> int:
    """RK4 sub-steps per sample so that each is at most 1 ms (energy drift < 1e-7 / 10 s)."""
    return max(1, math.ceil(dt / 1.0e-3 - 1e-9))


class Plant:
    """The physical arm with its amplifier.

    params: true physical parameters (may differ from the nominal model the observer
    and controller use); x0: (4,) initial state [q1, q1dot, q2, q2dot] in rad, rad/s;
    hidden_torque: a constant torque [V] added at the motor that no other component
    knows of (a plant-side disturbance); effects: rig effects (see pendubot_sim.effects),
    fixed for the plant's life. The integrator of each step length is made once
    (`pendubot_model.model.rk4_stepper`), and again when ``params`` is replaced.
    """

    def __init__(self, params: PendubotParams = NOMINAL,
                 x0: tuple[float, float, float, float] = (-math.pi / 2, 0.0, 0.0, 0.0),
                 hidden_torque: float = 0.0, effects: PlantEffects = NO_EFFECTS) -> None:
        self._steppers: dict[tuple[float, int], StepFunction] = {}
        self._sample: tuple[float, StepFunction | None] = (math.nan, None)
        self.params = params
        self.hidden_torque = 0.0
        self.set_hidden_torque(hidden_torque)
        self.effects = effects
        self._effects_on = effects.active
        self._delay = DelayLine(effects.delay_samples)
        self._lag = FirstOrderLag(effects.amplifier_time_constant)
        self._torques = TorqueDisturbances(effects)
        self.t = 0.0  # time [s] since the start, sum of the steps' dt
        self.stuck = (False, False)  # stick-slip: joints held by static friction
        self.reset(x0)

    @property
    def params(self) -> PendubotParams:
        """The true physical parameters (replacing them remakes the integrators)."""
        return self._params

    @params.setter
    def params(self, params: PendubotParams) -> None:
        self._params = params
        self._sticks = params.sticks
        self._steppers.clear()
        self._sample = (math.nan, None)

    def _stepper(self, dt: float, substeps: int) -> StepFunction:
        """RK4 of the true arm over dt [s] in ``substeps`` equal sub-steps."""
        key = (dt, substeps)
        step = self._steppers.get(key)
        if step is None:
            if len(self._steppers) >= 64:  # irregular steps: start afresh
                self._steppers.clear()
            step = self._steppers[key] = rk4_stepper(self._params, dt, substeps)
        return step

    def reset(self, x0: tuple[float, float, float, float]) -> None:
        """Put the arm in state x0: (4,) [rad, rad/s]."""
        x = tuple(float(v) for v in x0)
        if len(x) != 4 or not all(math.isfinite(v) for v in x):
            raise ValueError(f'x0 must be four finite numbers, got {x!r}')
        self.x = (x[0], x[1], x[2], x[3])
        self.stuck = (False, False)

    def restart(self, x0: tuple[float, float, float, float]) -> None:
        """Put the arm at rest in state x0: (4,) [rad, rad/s] with the amplifier at rest too
        (no delayed command left, the lag's output 0 V); the torque noise and pulses and
        the time ``t`` run on."""
        self.reset(x0)
        self._delay = DelayLine(self.effects.delay_samples)
        self._lag = FirstOrderLag(self.effects.amplifier_time_constant)

    def set_hidden_torque(self, torque: float) -> None:
        """Set the hidden motor-side torque disturbance [V]."""
        if not math.isfinite(torque):
            raise ValueError(f'hidden torque must be finite, got {torque!r}')
        self.hidden_torque = float(torque)

    def applied_voltage(self, command: float) -> float:
        """Amplifier output [V] for a command [V]; a non-finite command is refused."""
        if not math.isfinite(command):
            raise ValueError(f'motor voltage must be finite, got {command!r}')
        return saturate_voltage(command, self.params)

    def step(self, command: float, dt: float) -> float:
        """Apply ``command`` [V] over dt [s]; return the voltage actually applied [V].

        A non-finite command raises ValueError and leaves the state unchanged.
        """
        if not self._effects_on and not self._sticks:
            applied = self.applied_voltage(command)
            last_dt, step = self._sample
            if dt != last_dt or step is None:  # step is None only while last_dt is nan
                step = self._stepper(dt, rk4_substeps(dt))
                self._sample = (dt, step)
            self.x = step(*self.x, applied + self.hidden_torque)
            self.t += dt
            return applied
        applied = self.applied_voltage(command)
        e = self.effects
        applied = saturate_voltage(dac_output(self._delay.push(command), e.dac_bits,
                                              self.params.voltage_limit), self.params)
        extra = self.hidden_torque + self._torques.noise() + self._torques.pulse(self.t)
        n = rk4_substeps(dt)
        h = dt / n
        x, stuck = self.x, self.stuck
        step = None if self._sticks else self._stepper(h, 1)
        for _ in range(n):
            tau = self._lag.advance(applied, h) + extra
            if step is None:
                x, stuck = stick_slip_substep(x, stuck, tau, h, self.params)
            else:
                x = step(*x, tau)
        self.x, self.stuck = x, stuck
        self.t += dt
        return applied

    def state(self) -> np.ndarray:
        """The exact state (4,) [q1, q1dot, q2, q2dot]."""
        return np.array(self.x)

    def measure(self, encoders: Encoders) -> tuple[float, float]:
        """Encoder readings (2,) [rad] of the current angles."""
        return encoders.read(self.x[0], self.x[2])
