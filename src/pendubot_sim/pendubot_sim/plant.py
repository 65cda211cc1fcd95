"""The simulated arm: state, amplifier, optional hidden torque disturbance, sampling.

`Plant` integrates the model over one sample with the amplifier output held
(zero-order hold, as the D/A card does) and measures the angles with `Encoders`.
"""

from __future__ import annotations

import math

import numpy as np

from pendubot_sim.encoders import Encoders
from pendubot_sim.model import NOMINAL, PendubotParams, rk4_step, saturate_voltage


def rk4_substeps(dt: float) -> int:
    """RK4 sub-steps per sample so that each is at most 1 ms (energy drift < 1e-7 / 10 s)."""
    return max(1, math.ceil(dt / 1.0e-3 - 1e-9))


class Plant:
    """The physical arm with its amplifier.

    params: true physical parameters (may differ from the nominal model the observer
    and controller use); x0: (4,) initial state [q1, q1dot, q2, q2dot] in rad, rad/s;
    hidden_torque: a constant torque [V] added at the motor that no other component
    knows of (a plant-side disturbance).
    """

    def __init__(self, params: PendubotParams = NOMINAL,
                 x0: tuple[float, float, float, float] = (-math.pi / 2, 0.0, 0.0, 0.0),
                 hidden_torque: float = 0.0) -> None:
        self.params = params
        self.hidden_torque = 0.0
        self.set_hidden_torque(hidden_torque)
        self.reset(x0)

    def reset(self, x0: tuple[float, float, float, float]) -> None:
        """Put the arm in state x0: (4,) [rad, rad/s]."""
        x0 = tuple(float(v) for v in x0)
        if len(x0) != 4 or not all(math.isfinite(v) for v in x0):
            raise ValueError(f'x0 must be four finite numbers, got {x0!r}')
        self.x = x0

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
        applied = self.applied_voltage(command)
        self.x = rk4_step(self.x, applied + self.hidden_torque, dt, self.params,
                          rk4_substeps(dt))
        return applied

    def state(self) -> np.ndarray:
        """The exact state (4,) [q1, q1dot, q2, q2dot]."""
        return np.array(self.x)

    def measure(self, encoders: Encoders) -> tuple[float, float]:
        """Encoder readings (2,) [rad] of the current angles."""
        return encoders.read(self.x[0], self.x[2])
