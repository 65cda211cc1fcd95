"""The controller's ``enable`` switch over its supervisor, free of ROS.

Disabled (`EnableGate.request` with False), every sample from the next on is answered with
0 V (no disturbance added either) in the phase `IDLE`, and the supervisor is not stepped:
it waits as it was. Enabled again, the supervisor recovers as after lost estimates (it
settles the arm and swings it up again). A request that changes nothing (enable while
enabled) succeeds and says so; a controller that is stopping refuses (success false, why).
The controller starts enabled.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

from pendubot_controller.supervisor import Command, Supervisor, finite_state

#: The phase of a disabled controller (``controller_state``'s phase, /diagnostics' message).
IDLE = 'idle'


class EnableGate:
    """Enabled or idle: `update` is the supervisor's, or 0 V while idle."""

    def __init__(self, supervisor: Supervisor) -> None:
        self.supervisor = supervisor
        self.enabled = True
        #: how often it was disabled and enabled again
        self.disables = 0
        self.enables = 0

    def request(self, on: bool, stopping: bool = False) -> tuple[bool, str]:
        """A call of the service (``std_srvs/SetBool``): (success, message). ``stopping``:
        the controller is stopping and answers no further sample."""
        on = bool(on)
        if stopping:
            return False, 'the controller is stopping: it answers no further sample'
        if on == self.enabled:
            return True, 'enabled already' if on else 'disabled already (idle, 0 V)'
        self.enabled = on
        if on:
            self.enables += 1
            self.supervisor.notify_estimates_lost()  # settle, then swing up again
            return True, 'enabled: the arm is settled and swung up again'
        self.disables += 1
        return True, 'disabled: 0 V from the next sample until enabled again'

    def update(self, t: float, x: Sequence[float]) -> Command:
        """The command of the sample at t [s] for the estimate x: (4,) [q1, q1dot, q2, q2dot]
        in rad, rad/s (ValueError for a non-finite one, as the supervisor's)."""
        if self.enabled:
            return self.supervisor.update(t, x)
        finite_state(x)
        if not math.isfinite(t):
            raise ValueError(f'supervisor input must be a finite time, got {t!r}')
        return Command(0.0, 0.0, 0.0, IDLE, self.supervisor.settings.integrator_mode)
