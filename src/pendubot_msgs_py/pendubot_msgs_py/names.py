"""Topic, node and joint names of the Pendubot lab interface (docs/design.md).

Topic names are relative (no leading slash) so that ``__ns`` remaps a whole rig; only
``/diagnostics`` and ``/clock`` are absolute, as ROS 2 tools expect them there.
"""

from typing import Final

#: sim -> observer: ``sensor_msgs/JointState``, quantised angles and applied voltage.
ENCODERS_TOPIC: Final = 'encoders'
#: controller -> sim: ``std_msgs/Float64``, amplifier command [V].
MOTOR_VOLTAGE_TOPIC: Final = 'motor_voltage'
#: observer -> controller: ``sensor_msgs/JointState``, estimated positions and velocities.
JOINT_STATES_TOPIC: Final = 'joint_states'
#: sim -> anyone: ``sensor_msgs/JointState``, exact state for analysis.
TRUE_STATE_TOPIC: Final = 'true_state'
#: controller -> anyone: ``diagnostic_msgs/DiagnosticStatus``, see ``controller_state``.
CONTROLLER_STATE_TOPIC: Final = 'controller_state'
#: recorder -> sim: ``std_msgs/Header``, a recorder's progress in lockstep: ``frame_id`` names
#: the recorder (unique per recorder), ``stamp`` is the newest sample time up to which it has
#: every message (``stamp.sec`` = -1: none yet); the sim runs at most ``recorder_window``
#: steps ahead of the slowest recorder that reports here.
RECORDER_PROGRESS_TOPIC: Final = 'recorder_progress'
#: every lab node -> lockstep recorders: ``std_msgs/UInt8MultiArray``, the node's own messages
#: of the sample topics, a batch at a time (`pendubot_msgs_py.record_feed`).
RECORD_FEED_TOPIC: Final = 'record_feed'
#: ``diagnostic_msgs/DiagnosticArray`` of every node.
DIAGNOSTICS_TOPIC: Final = '/diagnostics'
#: ``rosgraph_msgs/Clock``, published by the sim in lockstep mode.
CLOCK_TOPIC: Final = '/clock'

#: sim -> anyone: ``std_msgs/String``, the arm's URDF (pendubot_model.urdf), published once,
#: transient local (``ROBOT_DESCRIPTION_QOS``), so a late subscriber gets it too.
ROBOT_DESCRIPTION_TOPIC: Final = 'robot_description'

#: Services, in the node's private namespace (``/<ns>/pendubot_sim/reset``):
#: ``std_srvs/Trigger``, the arm at rest in its initial state at the next step;
RESET_SERVICE: Final = '~/reset'
#: ``std_srvs/SetBool``, the controller on (true: settle, then swing up) or idle (0 V).
ENABLE_SERVICE: Final = '~/enable'

SIM_NODE: Final = 'pendubot_sim'
OBSERVER_NODE: Final = 'pendubot_observer'
CONTROLLER_NODE: Final = 'pendubot_controller'

#: Joint names in message order: index 0 is the driven shoulder, index 1 the free elbow.
JOINT_NAMES: Final = ('shoulder', 'elbow')

#: The task each node's ``/diagnostics`` status reports on; the status is named
#: ``'<node>: <task>'`` (as diagnostic_updater names it), e.g. ``'pendubot_sim: loop'``.
DIAGNOSTIC_TASKS: Final = {SIM_NODE: 'loop', OBSERVER_NODE: 'estimate',
                           CONTROLLER_NODE: 'supervisor'}

#: sim -> viewers: ``true_state`` thinned out for viewers (`pendubot_msgs_py.view_feed`).
VIEW_TRUE_STATE_TOPIC: Final = 'view/true_state'
#: observer -> viewers: ``joint_states`` thinned out for viewers.
VIEW_JOINT_STATES_TOPIC: Final = 'view/joint_states'
#: controller -> viewers: ``controller_state`` thinned out for viewers.
VIEW_CONTROLLER_STATE_TOPIC: Final = 'view/controller_state'
