"""The ``controller_state`` message: what the controller did at one sample.

No custom message type can be generated in this project, so the state travels as a
``diagnostic_msgs/DiagnosticStatus`` on ``CONTROLLER_STATE_TOPIC`` (one message per control
step, published with ``RECORD_QOS``, also known as ``STATE_QOS``):

``name``
    the controller node name, ``'pendubot_controller'`` by default.
``level``
    ``DiagnosticStatus.OK`` unless the controller says otherwise.
``message``
    the supervisor phase (e.g. ``'swing_up'``, ``'balance'``).
``values`` (``KeyValue`` list, in this order; unknown extra keys are allowed and returned)
    ``stamp_ns``
        stamp of the ``joint_states`` sample the command answers [ns], decimal integer.
    ``phase``
        same as ``message``.
    ``mode``
        integrator mode: ``'none'``, ``'integral'`` or ``'conditional'``.
    ``u_law``
        control law output before the disturbance is added [V].
    ``voltage``
        commanded voltage published on ``motor_voltage`` [V] (law + disturbance).
    ``disturbance``
        disturbance voltage added to the law output [V].
    ``sigma``
        conditional integrator state, ``nan`` when that integrator is not running.
    ``zeta``
        integral state of the plain integral controller, ``nan`` when not running.
    ``state.<name>``
        any other state the balance law reports by name (docs/controllers.md), after
        the keys above; none for the built-in laws.

Floats are written with ``repr()`` (shortest string that parses back to the same float),
so every value, ``nan`` and ``inf`` included, round-trips exactly.
"""

from collections.abc import Mapping
import operator
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from .names import CONTROLLER_NODE
from .validation import MessageError, check_finite, check_stamp_ns

#: Float fields that must be finite.
FINITE_FIELDS = ('u_law', 'voltage', 'disturbance')
#: Float fields that may be ``nan`` (state not in use).
OPTIONAL_FIELDS = ('sigma', 'zeta')
#: Prefix of the keys of a balance law's other states.
STATE_PREFIX = 'state.'
#: Every key ``parse_controller_state`` requires in ``values``.
REQUIRED_KEYS = ('stamp_ns', 'phase', 'mode') + FINITE_FIELDS + OPTIONAL_FIELDS


def make_controller_state(
    stamp_ns: int,
    phase: str,
    mode: str,
    u_law: float,
    voltage: float,
    disturbance: float,
    sigma: float = float('nan'),
    zeta: float = float('nan'),
    *,
    states: Mapping[str, float] | None = None,
    name: str = CONTROLLER_NODE,
    level: bytes = DiagnosticStatus.OK,
) -> DiagnosticStatus:
    """Build a ``controller_state`` message (fields and units in the module docstring);
    ``states``: the law's states by name, of which all but sigma and zeta become
    ``state.<name>`` keys."""
    stamp_ns = operator.index(stamp_ns)
    check_stamp_ns(stamp_ns, 'controller_state')
    values = [
        KeyValue(key='stamp_ns', value=str(stamp_ns)),
        KeyValue(key='phase', value=str(phase)),
        KeyValue(key='mode', value=str(mode)),
        KeyValue(key='u_law', value=repr(float(u_law))),
        KeyValue(key='voltage', value=repr(float(voltage))),
        KeyValue(key='disturbance', value=repr(float(disturbance))),
        KeyValue(key='sigma', value=repr(float(sigma))),
        KeyValue(key='zeta', value=repr(float(zeta))),
    ]
    if states:
        values += [KeyValue(key=key, value=repr(float(value)))
                   for key, value in list(state_values(states).items())[2:]]
    return DiagnosticStatus(
        level=level, name=name, message=str(phase), hardware_id='', values=values
    )


def state_values(states: Mapping[str, float]) -> dict[str, float]:
    """The state keys of a ``controller_state`` message from a law's states by name:
    ``sigma`` and ``zeta`` (nan where the law has none), then ``state.<name>`` for each
    other state, in order."""
    nan = float('nan')
    values = {'sigma': states.get('sigma', nan), 'zeta': states.get('zeta', nan)}
    if len(states) > ('sigma' in states) + ('zeta' in states):
        values.update({STATE_PREFIX + k: v for k, v in states.items()
                       if k not in OPTIONAL_FIELDS})
    return values


def parse_controller_state(msg: DiagnosticStatus) -> dict[str, Any]:
    """Return the fields of a ``controller_state`` message as a dict.

    Keys: ``name`` (str), ``level`` (bytes), ``stamp_ns`` (int, ns), ``phase``, ``mode``
    (str), ``u_law``, ``voltage``, ``disturbance``, ``sigma``, ``zeta`` (float, V or
    integrator units), ``states`` (name -> float: sigma and zeta and every
    ``state.<name>`` key), plus any extra keys as strings. Raises ``MessageError`` on missing,
    duplicated or malformed values, a negative stamp, non-finite ``u_law``/``voltage``/
    ``disturbance``, or ``message`` differing from ``phase``.
    """
    raw: dict[str, str] = {}
    for item in msg.values:
        if item.key in raw:
            raise MessageError(f'controller_state has the key {item.key!r} twice')
        raw[item.key] = item.value
    missing = [key for key in REQUIRED_KEYS if key not in raw]
    if missing:
        raise MessageError(f'controller_state lacks the keys {missing!r}')
    try:
        stamp_ns = int(raw['stamp_ns'])
    except ValueError:
        raise MessageError(
            f'controller_state stamp_ns must be an integer, got {raw["stamp_ns"]!r}'
        ) from None
    check_stamp_ns(stamp_ns, 'controller_state')
    if msg.message != raw['phase']:
        raise MessageError(
            f'controller_state message {msg.message!r} differs from phase {raw["phase"]!r}'
        )
    state: dict[str, Any] = dict(raw)
    state.update(name=msg.name, level=msg.level, stamp_ns=stamp_ns)
    for key in FINITE_FIELDS + OPTIONAL_FIELDS:
        try:
            state[key] = float(raw[key])
        except ValueError:
            raise MessageError(
                f'controller_state {key} must be a float, got {raw[key]!r}'
            ) from None
    for key in FINITE_FIELDS:
        check_finite(state[key], f'controller_state {key}')
    states = {'sigma': state['sigma'], 'zeta': state['zeta']}
    for key, text in raw.items():
        if key.startswith(STATE_PREFIX):
            try:
                states[key[len(STATE_PREFIX):]] = float(text)
            except ValueError:
                raise MessageError(
                    f'controller_state {key} must be a float, got {text!r}') from None
    state['states'] = states
    return state
