"""A controller of one's own (a spec, see `own_controller`) as the rig's controller node.

    python -m pendubot_controller.controller_host SPEC [--ros-args ...]
    start_graph --clock lockstep \\
        --controller-command 'python -m pendubot_controller.controller_host my_pkg.lqr:Lqr'

Runs the object that SPEC makes through `own_controller.OwnController`, as the in-process
loop does (`closed_loop.LoopConfig.controller`), so the same spec gives the same bits
in-process and on the lockstep graph. Named ``pendubot_controller`` like the lab's node, it
answers every valid ``joint_states`` message with one ``motor_voltage`` command (sent as
serialized bytes, held in lockstep until the sim's subscription is matched), publishes
``controller_state`` while anyone subscribes (``phase`` the object's, ``mode`` ``own``,
``u_law`` its output, sigma and zeta nan) and once a second its ``/diagnostics`` (samples,
faults). Parameters: ``disturbance_voltage`` and ``disturbance_in_swing_up``, the lab
controller's, added as `OwnController` says. A spec that names nothing loadable ends it at
once with the reason and exit status 2.
"""

from __future__ import annotations

from collections.abc import Mapping
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_controller.controller_node import SUPERVISOR_PARAMETERS
from pendubot_controller.law_registry import LawSpecError
from pendubot_controller.own_controller import OwnController
from pendubot_model.param_spec import flag, number
from pendubot_msgs_py.controller_state import make_controller_state
from pendubot_msgs_py.diagnostics import Diagnostics, RejectCounter
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
)
from pendubot_msgs_py.node_params import ParameterBank, ParamValue
from pendubot_msgs_py.node_tools import loop_answer_publisher, spin_node
from pendubot_msgs_py.qos import LOOP_QOS, RECORD_QOS
from pendubot_msgs_py.validation import MAX_ANGLE, MAX_RATE, MessageError, check_within
from pendubot_msgs_py.wire import decode_joint_states, encode_voltage

#: The lab controller's parameters the host has too: the disturbance.
PARAMETERS = [s for s in SUPERVISOR_PARAMETERS
              if s.name in ('disturbance_voltage', 'disturbance_in_swing_up')]
#: ``mode`` of the host's ``controller_state``.
MODE = 'own'
#: Exit status when SPEC names no controller.
BAD_SPEC = 2


class ControllerHost(Node):
    """The rig's controller node, running ``own`` (an `OwnController`)."""

    def __init__(self, own: OwnController, **node_kw: Any) -> None:
        super().__init__(CONTROLLER_NODE, **node_kw)
        self.own = own
        self.ros_params = ParameterBank(self, PARAMETERS, apply=self._apply)
        self._apply(self.ros_params.values)
        self.rejects = RejectCounter(self)
        self.diagnostics = Diagnostics(self)
        self.voltage_pub = loop_answer_publisher(self, Float64, MOTOR_VOLTAGE_TOPIC)
        self.state_pub = self.create_publisher(DiagnosticStatus, CONTROLLER_STATE_TOPIC,
                                               RECORD_QOS)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_estimate, LOOP_QOS,
                                 raw=True)
        self.samples = 0
        self._warned_faults = 0
        self.create_timer(1.0, self._publish_diagnostics)

    def _apply(self, changes: Mapping[str, ParamValue]) -> None:
        if 'disturbance_voltage' in changes:
            self.own.disturbance = number(changes, 'disturbance_voltage')
        if 'disturbance_in_swing_up' in changes:
            self.own.in_swing_up = flag(changes, 'disturbance_in_swing_up')

    def _on_estimate(self, data: bytes) -> None:
        """data: a serialized ``joint_states`` message."""
        try:
            stamp_ns, x = decode_joint_states(data)
            check_within(x[0::2], MAX_ANGLE, 'joint_states position')
            check_within(x[1::2], MAX_RATE, 'joint_states velocity')
        except (MessageError, ValueError) as err:
            self.rejects.reject(JOINT_STATES_TOPIC, str(err))
            return
        voltage, u, disturbance, _ = self.own.step(stamp_ns * 1e-9, x)
        self.voltage_pub.publish(encode_voltage(voltage))  # first: the loop waits for it
        self.samples += 1
        if self.own.faults > self._warned_faults:
            self._warned_faults = self.own.faults
            self.get_logger().warning(f'{self.own.first_fault}: taken as 0 V '
                                      f'({self.own.faults} such samples so far)',
                                      throttle_duration_sec=2.0)
        if self.state_pub.get_subscription_count() > 0:  # nobody listening: not built
            self.state_pub.publish(make_controller_state(
                stamp_ns, self.own.phase or '', MODE, u, voltage, disturbance))

    def _publish_diagnostics(self) -> None:
        self.diagnostics.publish(
            f'running {self.own.spec}' if self.samples else 'waiting for joint_states',
            {'mode': MODE, 'spec': self.own.spec, 'samples': self.samples,
             'faults': self.own.faults, **self.rejects.as_values()})


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    plain = remove_ros_args(argv)[1:]
    if len(plain) != 1:
        print('usage: python -m pendubot_controller.controller_host SPEC [--ros-args ...]',
              file=sys.stderr)
        return BAD_SPEC
    try:
        own = OwnController(plain[0])
    except LawSpecError as err:
        print(f'controller_host: {err}', file=sys.stderr)
        return BAD_SPEC
    spin_node(lambda: ControllerHost(own), argv)
    return 0


if __name__ == '__main__':
    sys.exit(main())
