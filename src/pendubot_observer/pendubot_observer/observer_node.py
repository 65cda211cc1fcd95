"""pendubot_observer: the high-gain observer as a ROS 2 node.

Answers every valid ``encoders`` message with one ``joint_states`` message carrying the
estimated angles and velocities, stamped with the encoder sample's stamp (both taken and
sent as serialized bytes, see pendubot_msgs_py.wire), and the same bytes thinned out for
viewers on ``view/joint_states`` (see pendubot_msgs_py.view_feed). The applied voltage
(``effort[0]``) drives the observer's model term. Invalid messages (wrong names or
lengths, non-finite or absurd values, a stamp going backwards or far ahead of the node's
clock) are dropped, counted and reported on ``/diagnostics``; the estimate is never
touched by them. An estimate that runs away (beyond the plausibility bounds of node_tools)
restarts the observer at the measurement.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState

from pendubot_model.model import NOMINAL
from pendubot_msgs_py.diagnostics import Diagnostics, RejectCounter
from pendubot_msgs_py.names import (
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    OBSERVER_NODE,
    VIEW_JOINT_STATES_TOPIC,
)
from pendubot_msgs_py.node_params import ParameterBank, ParamSpec, ParamValue
from pendubot_msgs_py.node_tools import check_not_ahead, loop_answer_publisher, spin_node
from pendubot_msgs_py.qos import LOOP_QOS
from pendubot_msgs_py.quick_log import QuickLog
from pendubot_msgs_py.record_feed import RecordFeed
from pendubot_msgs_py.stamp_guard import StampGuard, StampVerdict
from pendubot_msgs_py.validation import (
    MAX_ANGLE,
    MAX_RATE,
    MAX_VOLTAGE,
    MessageError,
    check_within,
)
from pendubot_msgs_py.view_feed import ViewFeed
from pendubot_msgs_py.wire import decode_encoders, encode_joint_states
from pendubot_observer.high_gain_observer import DEFAULT_EPSILON, HighGainObserver

PARAMETERS = [
    ParamSpec('epsilon', DEFAULT_EPSILON, 'observer time scale eps [s]: poles at -1/eps',
              float_range=(1e-4, 1.0)),
    ParamSpec('max_gap', 0.1, 'a gap between encoder samples longer than this [s] restarts '
              'the observer at the measurement', float_range=(1e-3, 60.0)),
]


class PendubotObserver(Node):
    """Velocity estimation from encoder angles and the applied voltage."""

    def __init__(self, **node_kw: Any) -> None:
        """node_kw: keyword arguments of rclpy's Node (e.g. context, parameter_overrides)."""
        super().__init__(OBSERVER_NODE, **node_kw)
        self.ros_params = ParameterBank(self, PARAMETERS, apply=self._apply)
        self.observer = HighGainObserver(NOMINAL, self.ros_params.number('epsilon'),
                                         max_gap=self.ros_params.number('max_gap'))
        self.rejects = RejectCounter(self)
        self.log = QuickLog(self.get_logger())  # the sample path's lines (quick_log)
        self.stamps = StampGuard()
        self.diagnostics = Diagnostics(self)
        self.estimates_pub = loop_answer_publisher(self, JointState, JOINT_STATES_TOPIC)
        self.view_feed = ViewFeed(self, JointState, VIEW_JOINT_STATES_TOPIC)
        self.record_feed = RecordFeed(self)  # joint_states for lockstep recorders
        self.create_subscription(JointState, ENCODERS_TOPIC, self._on_encoders, LOOP_QOS,
                                 raw=True)
        self.samples = 0
        self.restarts = 0
        self.create_timer(1.0, self._publish_diagnostics)

    def _apply(self, changes: Mapping[str, ParamValue]) -> None:
        if 'epsilon' in changes:
            self.observer.set_epsilon(self.ros_params.number('epsilon'))
        if 'max_gap' in changes:
            self.observer.max_gap = self.ros_params.number('max_gap')

    def _on_encoders(self, data: bytes) -> None:
        """data: a serialized ``encoders`` message."""
        try:
            stamp_ns, y, voltage = decode_encoders(data)
            # the bounds written out; check_within says what was refused
            if not (abs(y[0]) <= MAX_ANGLE and abs(y[1]) <= MAX_ANGLE):
                check_within(y, MAX_ANGLE, 'encoders position')
            if not abs(voltage) <= MAX_VOLTAGE:
                check_within((voltage,), MAX_VOLTAGE, 'encoders effort[0] (applied voltage)')
            check_not_ahead(self, stamp_ns, ENCODERS_TOPIC)
            if self.stamps.check(stamp_ns, ENCODERS_TOPIC) is StampVerdict.RESTART:
                self.log.warning('encoder clock restarted: restarting the observer')
                self.observer.estimate = None
            x = self.observer.step(stamp_ns * 1e-9, y, voltage)
        except (MessageError, ValueError) as err:
            self.rejects.reject(ENCODERS_TOPIC, str(err))
            return
        if not (abs(x[0]) <= MAX_ANGLE and abs(x[2]) <= MAX_ANGLE  # validation.within
                and abs(x[1]) <= MAX_RATE and abs(x[3]) <= MAX_RATE):
            # A jump in the readings (or an absurd voltage) made the estimate run away:
            # start again at the measurement rather than pass it on or keep it.
            self.restarts += 1
            self.log.warning(
                f'estimate ran away ({self.restarts} times so far): restarting the observer '
                'at the measurement', throttle_s=2.0)
            x = tuple(self.observer.reset(stamp_ns * 1e-9, y).tolist())
        self.samples += 1
        estimate = encode_joint_states(stamp_ns, x)
        recorded = self.record_feed.active()
        self.estimates_pub.publish(estimate)
        self.record_feed.published(JOINT_STATES_TOPIC, estimate, stamp_ns, recorded)
        if self.view_feed.due():
            self.view_feed.publish(estimate)

    def _publish_diagnostics(self) -> None:
        est = self.observer.estimate
        self.diagnostics.publish(
            'estimating' if est is not None else 'waiting for encoders',
            {'samples': self.samples, 'epsilon': self.observer.epsilon,
             'restarts': self.restarts,
             **({'q1dot': est[1], 'q2dot': est[3]} if est else {}),
             **self.rejects.as_values()})

    def destroy_node(self) -> None:
        feed = getattr(self, 'record_feed', None)  # None: refused before it was made
        if feed is not None:
            feed.close()  # the last batch, to the recorders
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    spin_node(PendubotObserver, args)


if __name__ == '__main__':
    main()
