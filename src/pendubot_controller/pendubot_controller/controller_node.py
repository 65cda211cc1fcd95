"""pendubot_controller: the swing-up/balance supervisor as a ROS 2 node.

Answers every valid ``joint_states`` message with one ``motor_voltage`` command (the law's
output plus the disturbance; both taken and sent as serialized bytes, see
pendubot_msgs_py.wire) and, while anyone subscribes, one ``controller_state``
message (phase, mode, u_law, sigma/zeta; see pendubot_msgs_py.controller_state; sent as
serialized bytes too, and not built at all with no reader). The supervisor's
settings are ROS parameters of the same names, changeable while it runs; a refused value
changes nothing.
When estimates stop for ``estimate_timeout`` the controller commands 0 V and, once they
return, recovers from hanging (settle, then a fresh swing-up). Malformed or absurd
estimates (beyond the plausibility bounds of node_tools) and stamps going backwards or far
ahead of the node's clock are dropped and counted; they never reach the supervisor.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_controller.gains import GAIN_SOURCES, gains_for
from pendubot_controller.laws import MODES
from pendubot_controller.supervisor import SWING_UP_METHODS, Supervisor, SupervisorSettings
from pendubot_model.model import NOMINAL
from pendubot_msgs_py.diagnostics import Diagnostics, RejectCounter
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    VIEW_CONTROLLER_STATE_TOPIC,
)
from pendubot_msgs_py.node_params import ParameterBank, ParamSpec, ParamValue
from pendubot_msgs_py.node_tools import check_not_ahead, loop_answer_publisher, spin_node
from pendubot_msgs_py.qos import LOOP_QOS, RECORD_QOS
from pendubot_msgs_py.stamp_guard import StampGuard, StampVerdict
from pendubot_msgs_py.validation import MAX_ANGLE, MAX_RATE, MessageError, check_within
from pendubot_msgs_py.view_feed import ViewFeed
from pendubot_msgs_py.wire import decode_joint_states, encode_controller_state, encode_voltage

_D = SupervisorSettings()
SUPERVISOR_PARAMETERS = [
    ParamSpec('integrator_mode', _D.integrator_mode, 'balance law: linear state feedback, '
              'traditional integral action or the conditional integrator', choices=MODES),
    ParamSpec('mu', _D.mu, 'conditional integrator boundary layer width (> 0)',
              float_range=(1e-4, 100.0)),
    ParamSpec('disturbance_voltage', _D.disturbance_voltage, 'constant disturbance d added '
              'to the balance law output, V = u_law + d [V] (thesis experiment: -1.6)',
              float_range=(-10.0, 10.0)),
    ParamSpec('disturbance_in_swing_up', _D.disturbance_in_swing_up,
              'also add the disturbance during swing-up and settling'),
    ParamSpec('target_q1', _D.target_q1, 'balance target: link 1 angle [rad]; link 2 is '
              'upright (q2 = pi/2 - q1)', float_range=(-math.pi, math.pi)),
    ParamSpec('gain_source', _D.gain_source, 'balance gains: the thesis Appendix A values '
              '(75 deg only) or designed from the model for the target', choices=GAIN_SOURCES),
    ParamSpec('swing_up_kp', _D.swing_up_kp, 'swing-up link-1 stiffness kp [1/s^2]',
              float_range=(1e-3, 1e4)),
    ParamSpec('swing_up_kd', _D.swing_up_kd, 'swing-up link-1 damping kd [1/s]',
              float_range=(1e-3, 1e3)),
    ParamSpec('catch_window', _D.catch_window, 'switch to balance when |q1 - q1_ref| and '
              '|q1 + q2 - pi/2| are both below this [rad]', float_range=(1e-3, math.pi)),
    ParamSpec('fall_angle', _D.fall_angle, 'a fall: link 2 further than this from upright '
              'while balancing [rad]', float_range=(1e-3, math.pi)),
    ParamSpec('settle_kp', _D.settle_kp, 'settling PD on link 1 (hanging) [V/rad]',
              float_range=(1e-3, 1e3)),
    ParamSpec('settle_kd', _D.settle_kd, 'settling PD on link 1 [V s/rad]',
              float_range=(1e-3, 1e3)),
    ParamSpec('settle_time', _D.settle_time, 'the arm must be still and hanging this long '
              'before a new swing-up [s]', float_range=(1e-3, 600.0)),
    ParamSpec('swing_up_method', _D.swing_up_method, 'pfl: the thesis PD swing-up; energy: '
              'energy pumping with an input-error observer, for a rig that is not ideal',
              choices=SWING_UP_METHODS),
    ParamSpec('swing_up_ke', _D.swing_up_ke, 'energy swing-up: pumping gain '
              '[1/(V rad s^2)]', float_range=(1e-3, 1e5)),
    ParamSpec('swing_up_a_max', _D.swing_up_a_max, 'energy swing-up: largest pumping '
              'acceleration of link 1 [rad/s^2]', float_range=(1e-3, 1e4)),
    ParamSpec('swing_up_energy', _D.swing_up_energy, 'energy swing-up: target link-2 energy '
              'as a multiple of its upright energy th5 g0', float_range=(0.1, 3.0)),
    ParamSpec('swing_up_coast', _D.swing_up_coast, 'energy swing-up: no pumping within this '
              'angle of upright [rad]', float_range=(1e-3, math.pi)),
    ParamSpec('swing_up_dob', _D.swing_up_dob, 'energy swing-up: bandwidth of the link-1 '
              'input-error observer [1/s]', float_range=(1e-3, 1e3)),
    ParamSpec('swing_up_timeout', _D.swing_up_timeout, 'energy swing-up: not caught within '
              'this long, settle and try again [s]', float_range=(1e-3, 600.0)),
    ParamSpec('retry_energy_step', _D.retry_energy_step, 'energy swing-up: change of the '
              'energy target per retry (+, -, +2x, -2x, ...)', float_range=(0.0, 1.0)),
    ParamSpec('catch_rate', _D.catch_rate, "energy swing-up: catch only with link 2's "
              'unstable mode (q1dot + q2dot) + sqrt(th5 g0 / th2) tilt below this, a third '
              'of it on the adverse side [rad/s]',
              float_range=(1e-3, 100.0)),
    ParamSpec('catch_rate_link1', _D.catch_rate_link1, 'energy swing-up: catch only with '
              '|q1dot| below this [rad/s]', float_range=(1e-3, 100.0)),
    ParamSpec('swing_up_estimate', _D.swing_up_estimate, 'energy swing-up: estimate link '
              "2's th5 g0 / th2 and th3 / th2 from its swings and pump and capture with them"),
    ParamSpec('swing_up_apex_gain', _D.swing_up_apex_gain, 'energy swing-up: gain of the '
              'energy-target correction from link 2 turning back short of upright or passing '
              'over it (0: off)', float_range=(0.0, 10.0)),
    ParamSpec('capture_time', _D.capture_time, 'energy swing-up: the capture law holds the '
              'arm this long before the balance law takes over [s]', float_range=(0.0, 60.0)),
]
PARAMETERS = SUPERVISOR_PARAMETERS + [
    # 0.2 s, not less: on a busy machine a node is sometimes held up for 50-70 ms, and a
    # hiccup taken for lost estimates drops a balanced arm. The amplifier's own watchdog
    # (the sim's command_timeout) has applied 0 V long before.
    ParamSpec('estimate_timeout', 0.2, 'no joint_states for this long [s, node clock]: '
              'command 0 V and recover when estimates return', float_range=(1e-3, 60.0)),
]
SETTING_NAMES = {f.name for f in fields(SupervisorSettings)}


def validate_settings(values: Mapping[str, ParamValue]) -> None:
    """Raise ValueError if the candidate parameter values are not a valid supervisor."""
    settings = SupervisorSettings(**{k: v for k, v in values.items() if k in SETTING_NAMES})
    gains_for(settings.gain_source, settings.target_q1, NOMINAL)


class PendubotController(Node):
    """Swing-up, balance with the selected integrator mode, fall and loss recovery."""

    def __init__(self, **node_kw: Any) -> None:
        """node_kw: keyword arguments of rclpy's Node (e.g. context, parameter_overrides)."""
        super().__init__(CONTROLLER_NODE, **node_kw)
        self.ros_params = ParameterBank(self, PARAMETERS, validate_settings, self._apply)
        self.supervisor = Supervisor(SupervisorSettings(
            **{k: v for k, v in self.ros_params.values.items() if k in SETTING_NAMES}), NOMINAL)
        self.rejects = RejectCounter(self)
        self.stamps = StampGuard()
        self.diagnostics = Diagnostics(self)
        self.voltage_pub = loop_answer_publisher(self, Float64, MOTOR_VOLTAGE_TOPIC)
        self.view_feed = ViewFeed(self, DiagnosticStatus, VIEW_CONTROLLER_STATE_TOPIC)
        self.state_pub = self.create_publisher(DiagnosticStatus, CONTROLLER_STATE_TOPIC,
                                               RECORD_QOS)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_estimate, LOOP_QOS,
                                 raw=True)
        self.last_command = None
        self.samples = 0
        self.stale = False
        self._last_receive_ns = None
        self._last_check_ns = None
        self.create_timer(0.01, self._check_estimates)
        self.create_timer(1.0, self._publish_diagnostics)

    def _apply(self, changes: Mapping[str, ParamValue]) -> None:
        settings = {k: v for k, v in changes.items() if k in SETTING_NAMES}
        if settings:
            self.supervisor.configure(**settings)
            self.get_logger().info(f'settings changed: {settings}')

    def _on_estimate(self, data: bytes) -> None:
        """data: a serialized ``joint_states`` message."""
        try:
            stamp_ns, x = decode_joint_states(data)
            # the bounds written out; check_within says what was refused
            if not (abs(x[0]) <= MAX_ANGLE and abs(x[2]) <= MAX_ANGLE):
                check_within(x[0::2], MAX_ANGLE, 'joint_states position')
            if not (abs(x[1]) <= MAX_RATE and abs(x[3]) <= MAX_RATE):
                check_within(x[1::2], MAX_RATE, 'joint_states velocity')
            received_ns = check_not_ahead(self, stamp_ns, JOINT_STATES_TOPIC)
            if self.stamps.check(stamp_ns, JOINT_STATES_TOPIC) is StampVerdict.RESTART:
                self.get_logger().warning('estimate clock restarted: recovering from hanging')
                self.supervisor.notify_estimates_lost()
            cmd = self.supervisor.update(stamp_ns * 1e-9, x)
        except (MessageError, ValueError) as err:
            self.rejects.reject(JOINT_STATES_TOPIC, str(err))
            return
        self.voltage_pub.publish(encode_voltage(cmd.voltage))  # first: the loop waits for it
        self._last_receive_ns = received_ns
        self.stale = False
        self.samples += 1
        self.last_command = cmd
        listened = self.state_pub.get_subscription_count() > 0
        viewed = self.view_feed.due()
        if listened or viewed:  # nobody listening: not built
            state = encode_controller_state(stamp_ns, cmd.phase, cmd.mode, cmd.u_law,
                                            cmd.voltage, cmd.disturbance,
                                            {'sigma': cmd.sigma, 'zeta': cmd.zeta})
            if listened:
                self.state_pub.publish(state)
            if viewed:
                self.view_feed.publish(state)

    def _check_estimates(self) -> None:
        """Stop driving when estimates stop; recover from hanging when they return."""
        now = self.get_clock().now().nanoseconds
        timeout = self.ros_params['estimate_timeout']
        # A check running late means this process was held up: estimates that came
        # meanwhile may still be queued behind this check. Judge at the next check.
        held_up = self._last_check_ns is not None and (now - self._last_check_ns) * 1e-9 > timeout
        self._last_check_ns = now
        if self._last_receive_ns is None or self.stale or held_up:
            return
        age = (now - self._last_receive_ns) * 1e-9
        if age > timeout:
            self.stale = True
            self.supervisor.notify_estimates_lost()
            self.voltage_pub.publish(encode_voltage(0.0))
            self.get_logger().warning(
                f'no joint_states for {age:.3f} s: commanding 0 V; will settle and swing '
                'up again when estimates return')

    def _publish_diagnostics(self) -> None:
        cmd = self.last_command
        self.diagnostics.publish(
            cmd.phase if cmd else 'waiting for joint_states',
            {'mode': self.supervisor.settings.integrator_mode, 'samples': self.samples,
             'catches': self.supervisor.catches, 'falls': self.supervisor.falls,
             'estimates_stale': self.stale, **self.rejects.as_values()},
            errors={'estimates stale': self.stale})


def main(args: list[str] | None = None) -> None:
    spin_node(PendubotController, args)


if __name__ == '__main__':
    main()
