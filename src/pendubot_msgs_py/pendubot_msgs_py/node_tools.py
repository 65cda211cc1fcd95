"""Small pieces every lab node uses: running it, counting bad input, diagnostics, publishing."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher

from .names import DIAGNOSTICS_TOPIC
from .qos import DIAGNOSTICS_QOS

#: Steady clock for timers that wait on discovery (a wall-clock process) even when the
#: node runs on simulated time, which stands still while the loop is not closed.
WALL_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)


class RejectCounter:
    """Counts dropped messages per topic and warns about them, throttled (every 2 s)."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self.counts: Counter[str] = Counter()

    def reject(self, topic: str, reason: str) -> None:
        self.counts[topic] += 1
        self._node.get_logger().warning(
            f'dropped a message on {topic}: {reason} ({self.counts[topic]} dropped so far)',
            throttle_duration_sec=2.0)

    def as_values(self) -> dict[str, int]:
        return {f'dropped_{topic}': n for topic, n in sorted(self.counts.items())}


class Diagnostics:
    """Publishes one DiagnosticStatus of this node on /diagnostics when `publish` is called."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)

    def publish(self, message: str, values: Mapping[str, Any],
                level: bytes = DiagnosticStatus.OK) -> None:
        status = DiagnosticStatus(
            level=level, name=self._node.get_fully_qualified_name(), message=message,
            hardware_id='pendubot',
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(array)


class HeldPublisher:
    """A publisher that never publishes into the void in lockstep.

    With ``hold=True``, a message published while the topic has no subscriber is kept
    (the newest one only) and sent by `flush` once a subscriber is matched: a lockstep
    answer is never lost to a start-up race. With ``hold=False`` it publishes directly.
    Call `flush` from a timer on `WALL_CLOCK`: simulated time does not move until the
    answer goes out.
    """

    def __init__(self, publisher: Publisher, hold: bool) -> None:
        self.publisher = publisher
        self.hold = hold
        self.pending: Any = None

    def publish(self, msg: Any) -> None:
        if self.hold and self.publisher.get_subscription_count() == 0:
            self.pending = msg
            return
        self.pending = None
        self.publisher.publish(msg)

    def flush(self) -> None:
        """Send the held message if a subscriber has appeared (call from a timer)."""
        if self.pending is not None and self.publisher.get_subscription_count() > 0:
            msg, self.pending = self.pending, None
            self.publisher.publish(msg)


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> None:
    """A node's main: init, spin until Ctrl-C or shutdown, then destroy and shut down."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
