"""A whole controller of one's own in place of the lab's supervisor, free of ROS.

A spec (`pendubot_controller.law_registry.load_object`, group `CONTROLLER_GROUP`: an
entry-point name, ``package.module:attr`` or ``path/file.py:attr``) names a class or a
factory. `OwnController` calls it once, with no arguments, and then the object's

    update(t, xhat) -> voltage

once a sample: t [s] the sample time, xhat (4,) float array [q1, q1dot, q2, q2dot]
[rad, rad/s] the observer's estimate (a fresh array each sample), voltage [V] the command
(the amplifier clips it). The in-process loop (`closed_loop.LoopConfig.controller`) and
the graph's host node (`controller_host`) both run it through `OwnController`, so a
controller gives the same bits in both.

A sample where ``update`` raises or returns nan, inf or anything but a real number
(``bool`` included) is a fault: the command is 0 V, the fault is counted (`faults`) and
the first one is kept (`first_fault`); the run goes on.

The disturbance is added as the lab's supervisor adds it, after the controller's output:
V = u + d, in balance (at the samples where the object's ``phase`` attribute is
``'balance'``), at every sample with ``in_swing_up`` or when the object has no ``phase``
attribute. What the loop records for such a controller: ``u_law`` = u (the object's
output, 0 V on a fault), ``voltage`` = V, ``sigma`` and ``zeta`` nan, and the phase its
``phase`` attribute names when it is one of the supervisor's phases (``swing_up``,
``balance``, ``settle``), else none (index -1; ``''`` on the graph).
"""

from __future__ import annotations

import math
import numbers
from typing import Protocol, cast

import numpy as np

from pendubot_controller.law_registry import CONTROLLER_GROUP, LawSpecError, load_object
from pendubot_controller.supervisor import PHASES

#: sigma and zeta of a controller of one's own: no integrator of the lab's runs.
NAN = math.nan


class Controller(Protocol):
    """What a controller object is known to have: ``update(t, xhat)``, returning
    anything (`command_of` judges it)."""

    def update(self, t: float, xhat: np.ndarray, /) -> object: ...


def make_controller(spec: str) -> Controller:
    """A fresh controller object of ``spec``: the class or factory it names, called with
    no arguments. LawSpecError with the reason if the spec names nothing loadable, not a
    callable, if the call raises, or if what it makes has no callable ``update``."""
    factory = load_object(spec, CONTROLLER_GROUP)
    if not callable(factory):
        raise LawSpecError(f'{spec!r} names a {type(factory).__name__}, not a class or '
                           'factory of a controller')
    try:
        controller = factory()
    except Exception as err:  # noqa: BLE001 - a user's constructor may raise anything
        raise LawSpecError(f'{spec!r}: making the controller failed: '
                           f'{type(err).__name__}: {err}') from err
    if not callable(getattr(controller, 'update', None)):
        raise LawSpecError(f'{spec!r} made a {type(controller).__name__} without an '
                           'update(t, xhat) method')
    return cast(Controller, controller)


def command_of(value: object) -> float | None:
    """``value`` as a finite command [V], None if it is not one (nan, inf, a non-number)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    voltage = float(value)
    return voltage if math.isfinite(voltage) else None


class OwnController:
    """Runs one controller object of a spec, one sample at a time.

    ``controller``: the object (`make_controller`); disturbance: d [V] and in_swing_up as
    the supervisor's ``disturbance_voltage`` and ``disturbance_in_swing_up`` (module
    docstring); ``faults``: samples whose ``update`` raised or returned no finite number
    (u = 0 V); ``first_fault``: what the first one was (None before it)."""

    def __init__(self, spec: str, disturbance: float = 0.0, in_swing_up: bool = False) -> None:
        self.spec = spec
        self.controller = make_controller(spec)
        self._update = self.controller.update
        self.disturbance = float(disturbance)
        self.in_swing_up = bool(in_swing_up)
        self._phased = hasattr(self.controller, 'phase')
        self.faults = 0
        self.first_fault: str | None = None

    @property
    def phase(self) -> str | None:
        """The controller's ``phase`` attribute if it is one of `PHASES`, else None."""
        phase = getattr(self.controller, 'phase', None)
        return phase if isinstance(phase, str) and phase in PHASES else None

    def update(self, t: float, xhat: tuple[float, float, float, float]) -> float:
        """The command [V] for the estimate xhat (4,) [rad, rad/s] at time t [s]; 0 V on a
        fault (counted)."""
        try:
            value = self._update(t, np.array(xhat, dtype=float))
        except Exception as err:  # noqa: BLE001 - a user's controller may raise anything
            return self._fault(t, f'raised {type(err).__name__}: {err}')
        voltage = command_of(value)
        if voltage is None:
            return self._fault(t, f'returned {value!r}, not a finite number')
        return voltage

    def disturbed(self) -> bool:
        """Whether the disturbance is added at this sample (after `update`)."""
        return (self.in_swing_up or not self._phased
                or getattr(self.controller, 'phase', None) == 'balance')

    def step(self, t: float, xhat: tuple[float, float, float, float]
             ) -> tuple[float, float, float, dict[str, float]]:
        """(V, u, d [V], states), the shape of `Supervisor.step`'s answer: the command
        V = u + d (d when `disturbed`, else 0), u the controller's output, no states."""
        u = self.update(t, xhat)
        d = self.disturbance if self.disturbance and self.disturbed() else 0.0
        return (u + d if d else u), u, d, {}

    def _fault(self, t: float, what: str) -> float:
        self.faults += 1
        if self.first_fault is None:
            self.first_fault = f'{self.spec}: at t = {t:.4f} s update {what}'
        return 0.0
