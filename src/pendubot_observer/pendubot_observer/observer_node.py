"""pendubot_observer: the high-gain observer as a ROS 2 node.

Answers every valid ``encoders`` message with one ``joint_states`` message carrying the
estimated angles and velocities, stamped with the encoder sample's stamp. The applied
voltage (``effort[0]``) drives the observer's model term. Invalid messages (wrong names or
lengths, non-finite values, a stamp going backwards) are dropped, counted and reported on
``/diagnostics``; the estimate is never touched by them.
"""

from __future__ import annotations

from collections.abc import Mapping

from rclpy.node import Node
from sensor_msgs.msg import JointState

from pendubot_msgs_py.conversions import make_joint_states, parse_encoders
from pendubot_msgs_py.names import ENCODERS_TOPIC, JOINT_STATES_TOPIC, OBSERVER_NODE
from pendubot_msgs_py.node_params import ParameterBank, ParamSpec, ParamValue
from pendubot_msgs_py.node_tools import (
    WALL_CLOCK,
    Diagnostics,
    HeldPublisher,
    RejectCounter,
    spin_node,
)
from pendubot_msgs_py.qos import LOOP_QOS
from pendubot_msgs_py.stamp_guard import StampGuard, StampVerdict
from pendubot_msgs_py.validation import MessageError
from pendubot_observer.high_gain_observer import DEFAULT_EPSILON, HighGainObserver
from pendubot_sim.model import NOMINAL

PARAMETERS = [
    ParamSpec('epsilon', DEFAULT_EPSILON, 'observer time scale eps [s]: poles at -1/eps',
              float_range=(1e-4, 1.0)),
    ParamSpec('max_gap', 0.1, 'a gap between encoder samples longer than this [s] restarts '
              'the observer at the measurement', float_range=(1e-3, 60.0)),
]


class PendubotObserver(Node):
    """Velocity estimation from encoder angles and the applied voltage."""

    def __init__(self) -> None:
        super().__init__(OBSERVER_NODE)
        self.params = ParameterBank(self, PARAMETERS, apply=self._apply)
        self.observer = HighGainObserver(NOMINAL, self.params['epsilon'],
                                         max_gap=self.params['max_gap'])
        self.rejects = RejectCounter(self)
        self.stamps = StampGuard()
        self.diagnostics = Diagnostics(self)
        lockstep = self.get_parameter('use_sim_time').value
        self.estimates_pub = HeldPublisher(
            self.create_publisher(JointState, JOINT_STATES_TOPIC, LOOP_QOS), hold=lockstep)
        self.create_subscription(JointState, ENCODERS_TOPIC, self._on_encoders, LOOP_QOS)
        self.samples = 0
        if lockstep:
            self.create_timer(0.02, self.estimates_pub.flush, clock=WALL_CLOCK)
        self.create_timer(1.0, self._publish_diagnostics)

    def _apply(self, changes: Mapping[str, ParamValue]) -> None:
        if 'epsilon' in changes:
            self.observer.set_epsilon(self.params['epsilon'])
        if 'max_gap' in changes:
            self.observer.max_gap = self.params['max_gap']

    def _on_encoders(self, msg: JointState) -> None:
        try:
            stamp_ns, y, voltage = parse_encoders(msg)
            if self.stamps.check(stamp_ns, ENCODERS_TOPIC) is StampVerdict.RESTART:
                self.get_logger().warning('encoder clock restarted: restarting the observer')
                self.observer.estimate = None
            x = self.observer.update(stamp_ns * 1e-9, (y[0], y[1]), voltage)
        except (MessageError, ValueError) as err:
            self.rejects.reject(ENCODERS_TOPIC, str(err))
            return
        self.samples += 1
        self.estimates_pub.publish(make_joint_states(stamp_ns, x))

    def _publish_diagnostics(self) -> None:
        est = self.observer.estimate
        self.diagnostics.publish(
            'estimating' if est is not None else 'waiting for encoders',
            {'samples': self.samples, 'epsilon': self.observer.epsilon,
             **({'q1dot': est[1], 'q2dot': est[3]} if est else {}),
             **self.rejects.as_values()})


def main(args: list[str] | None = None) -> None:
    spin_node(PendubotObserver, args)


if __name__ == '__main__':
    main()
