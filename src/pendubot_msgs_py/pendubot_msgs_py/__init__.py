"""The Pendubot lab interface: what a program needs to take part in a rig's graph.

The one place for the interface of docs/interface.md:

* ``names``: topic, node and joint names.
* ``qos``: ``LOOP_QOS``, ``RECORD_QOS`` (= ``STATE_QOS``), ``DIAGNOSTICS_QOS``.
* ``stamps``: exact ``builtin_interfaces/Time`` <-> integer nanoseconds.
* ``conversions``: ``make_*``/``parse_*`` for ``encoders``, ``joint_states``, ``true_state``,
  ``motor_voltage``; ``controller_state``: the controller's per-step record.
* ``wire``: ``encode_*``/``decode_*``, the same messages as serialized bytes (raw
  subscriptions, no message objects): the loop nodes' message path.
* ``validation``, ``stamp_guard``: ``MessageError``, the checks the parsers use, the
  plausibility bounds of a message, and the order of lockstep stamps.
* ``node_params``: how the nodes declare and validate their parameters.
* ``diagnostics``: ``/diagnostics`` in the lab's form (names, hardware id, levels) and
  reading statuses back.
* ``node_tools``: what every rig node shares at run time: lockstep answers, executors,
  signal handling.

The names most nodes need are re-exported here.
"""


from .controller_state import make_controller_state, parse_controller_state
from .conversions import (
    make_encoders,
    make_joint_states,
    make_true_state,
    make_voltage,
    parse_encoders,
    parse_joint_states,
    parse_true_state,
    parse_voltage,
)
from .names import (
    CLOCK_TOPIC,
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_TOPIC,
    ENCODERS_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    OBSERVER_NODE,
    SIM_NODE,
    TRUE_STATE_TOPIC,
)
from .qos import DIAGNOSTICS_QOS, LOOP_QOS, RECORD_QOS, STATE_QOS
from .stamps import ns_to_stamp, stamp_to_ns
from .validation import MessageError, check_finite

__all__ = [
    'CLOCK_TOPIC', 'CONTROLLER_NODE', 'CONTROLLER_STATE_TOPIC', 'DIAGNOSTICS_QOS',
    'DIAGNOSTICS_TOPIC', 'ENCODERS_TOPIC', 'JOINT_NAMES', 'JOINT_STATES_TOPIC', 'LOOP_QOS',
    'MOTOR_VOLTAGE_TOPIC', 'MessageError', 'OBSERVER_NODE', 'RECORD_QOS', 'SIM_NODE', 'STATE_QOS',
    'TRUE_STATE_TOPIC', 'check_finite', 'make_controller_state', 'make_encoders',
    'make_joint_states', 'make_true_state', 'make_voltage', 'ns_to_stamp',
    'parse_controller_state', 'parse_encoders', 'parse_joint_states', 'parse_true_state',
    'parse_voltage', 'stamp_to_ns',
]
