"""The swing-up interface (docs/swing-up.md#your-own-swing-up): what a swing-up is and how the
supervisor builds it.

A swing-up is a subclass of `SwingUp`, named by a spec like a balance law
(law_registry.py): a name registered in the entry-point group `SWING_UP_GROUP` (the lab's
``pfl`` and ``energy`` are registered there), ``package.module:Class`` or
``path/file.py:Class``. The supervisor's ``swing_up_method`` setting (the controller node's
parameter, the starter's ``--swing-up``) is that spec. The supervisor makes one instance per
spec and run, ``Class(settings, q1_ref, params)``, and then asks it once a sample, in the
phases it runs (supervisor.py):

- ``voltage(x, dt) -> float`` (required): the motor voltage [V] while swinging up;
- ``in_catch_window(x) -> bool``: caught, the balance law takes over (default: link 1
  within ``catch_window`` of q1_ref and link 2 within it of upright, wrapped);
- ``settle_voltage(x, dt) -> float``: the voltage while the arm is settled after a fall or
  a miss (default: the lab's brake on link 1 with its input-error observer, which brings
  the arm to hang straight down, `settle_brake`);
- ``ready_to_swing(x) -> bool``: whether a settled arm may be swung up again once it rests
  (default: both links within 0.1 rad of hanging);
- ``start(attempts)``, ``begin_settle()``, ``missed(overshot)``: a swing-up begins (after
  ``attempts`` that timed out), a settle begins, a swing-up missed (``overshot``: a catch
  that fell soon after, else not caught within ``swing_up_timeout``);
- ``reconfigure(settings, q1_ref, attempts)``: new settings or target (default: keeps them
  as ``self.settings``, ``self.q1_ref``);
- ``capture(t) -> (law, until) | None``: an object with ``voltage(x, dt)`` that holds the
  arm after a catch at t until ``until`` [s] before the balance law (default: None);
- ``advance(x, dt)``: called every sample before anything else when ``advances`` is True.

States x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s (the observer's estimate, a tuple of
floats); dt [s] since the last sample (0 at the first); voltages in V; settings: the
supervisor's `SupervisorSettings`; q1_ref [rad] the balance target; params: the nominal
model the controller uses. The supervisor keeps the catch, the balance law, fall detection,
the timeout and the retries around any swing-up, exactly as for the built-in ones.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from functools import lru_cache
import inspect
import math
from typing import TYPE_CHECKING, Any

from pendubot_controller.law_registry import SWING_UP_GROUP, LawSpecError, load_object
from pendubot_controller.swing_up.shared import LinkOneDisturbance, State, settle_brake
from pendubot_model.model import PendubotParams, upright_error, wrap_angle

if TYPE_CHECKING:
    from pendubot_controller.settings import SupervisorSettings

__all__ = ['SWING_UP_GROUP', 'SwingUp', 'build_swing_up', 'swing_up_class']

#: [rad] how close to hanging both links must be, by default, for a swing-up to start.
HANGING_WINDOW = 0.1


class SwingUp(ABC):
    """Base of a swing-up: every method but `voltage` has a default (module docstring).

    ``advances``: whether `advance` is called every sample; ``link2_must_rest``: whether
    both links (True) or link 1 alone must rest before a new swing-up.
    """

    advances: bool = False
    link2_must_rest: bool = True

    def __init__(self, settings: SupervisorSettings, q1_ref: float,
                 params: PendubotParams) -> None:
        self.params = params
        self.reconfigure(settings, q1_ref, 0)
        self._settle_dob = LinkOneDisturbance(settings.swing_up_dob)

    @abstractmethod
    def voltage(self, x: State, dt: float) -> float:
        """The motor voltage [V] while swinging up, at the estimate x: (4,)."""

    def reconfigure(self, settings: SupervisorSettings, q1_ref: float, attempts: int) -> None:
        """New settings or target; ``attempts``: swing-ups that timed out so far."""
        self.settings, self.q1_ref = settings, q1_ref

    def advance(self, x: State, dt: float) -> None:
        """Every sample, before anything else (only if ``advances``)."""
        return None

    def start(self, attempts: int) -> None:
        """A swing-up begins (after ``attempts`` that timed out)."""
        return None

    def begin_settle(self) -> None:
        """A settle begins: the default brake's input-error observer starts afresh."""
        self._settle_dob = LinkOneDisturbance(self.settings.swing_up_dob)

    def missed(self, overshot: bool) -> None:
        """A swing-up missed: caught but fell soon (``overshot``) or not caught in time."""
        return None

    def ready_to_swing(self, x: State) -> bool:
        """Both links within `HANGING_WINDOW` of hanging (the supervisor judges rest)."""
        return (abs(wrap_angle(x[0] + math.pi / 2)) < HANGING_WINDOW
                and abs(wrap_angle(x[2])) < HANGING_WINDOW)

    def in_catch_window(self, x: State) -> bool:
        """Link 1 within ``catch_window`` of q1_ref and link 2 within it of upright."""
        w = self.settings.catch_window
        return abs(wrap_angle(x[0] - self.q1_ref)) < w and upright_error(x[0], x[2]) < w

    def capture(self, t: float) -> tuple[Any, float] | None:
        """What holds the arm after a catch at t [s], and until when: nothing."""
        return None

    def settle_voltage(self, x: State, dt: float) -> float:
        """The lab's brake on link 1 (settle_kp, settle_kd) with its input-error observer."""
        s, dob = self.settings, self._settle_dob
        dob.advance(x[1], dt)
        return settle_brake(x, s.settle_kp, s.settle_kd, dob, self.params)


@lru_cache(maxsize=64)
def swing_up_class(spec: str) -> type[SwingUp]:
    """The `SwingUp` subclass that ``spec`` names (a registered name, ``module:Class`` or
    ``file.py:Class``; cached per spec). LawSpecError with the reason if it is unknown, does
    not import, is not a SwingUp subclass or leaves an abstract method unwritten."""
    found = load_object(spec, SWING_UP_GROUP)
    if not (isinstance(found, type) and issubclass(found, SwingUp)):
        what = found.__name__ if isinstance(found, type) else type(found).__name__
        raise LawSpecError(f'swing-up {spec!r} names {what}, not a subclass of '
                           'pendubot_controller.swing_up_api.SwingUp')
    if inspect.isabstract(found):
        missing = ', '.join(sorted(getattr(found, '__abstractmethods__', ())))
        raise LawSpecError(f'swing-up {spec!r}: {found.__name__} does not write {missing}')
    return found


def build_swing_up(spec: str, settings: SupervisorSettings, q1_ref: float,
                   params: PendubotParams) -> SwingUp:
    """A new instance of ``spec``'s swing-up for ``settings``, the target q1_ref [rad] and
    the nominal model ``params``; LawSpecError with the reason if it cannot be built."""
    kind = swing_up_class(spec)
    try:
        return kind(settings, q1_ref, params)
    except Exception as err:  # noqa: BLE001 - a user's swing-up may raise anything
        raise LawSpecError(f'swing-up {spec!r} does not construct: {type(err).__name__}: '
                           f'{err}') from err
