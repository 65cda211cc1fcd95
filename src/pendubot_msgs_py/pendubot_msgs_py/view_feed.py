"""Thinned-out copies of a per-sample topic for viewers (``view/true_state``, ...).

A viewer (the live view's 3D scene and plots) needs a few hundred samples a second at most,
while a lockstep loop runs thousands of steps a second. A `ViewFeed` publishes a node's
sample on ``view/<topic>`` (`VIEW_QOS`, best effort) at most `VIEW_FEED_RATE_HZ` times per
wall-clock second, and only while the feed has a subscriber: a subscriber of ``view/<topic>``
never costs the node or DDS more than that, whatever the loop's rate. The bytes are those
of the node's own topic for the same sample. The node publishes its loop topic first and
then asks `ViewFeed.due`, which costs one clock read per sample when the feed is not due;
nothing the loop computes depends on it.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from .qos import VIEW_QOS

#: [Hz] a feed sends at most this many samples per wall-clock second: what the live view
#: polls its plots at (``pendubot_lab.view.live_view.DEFAULT_MAX_RATE``).
VIEW_FEED_RATE_HZ = 200.0


class ViewFeed:
    """The publisher of ``topic`` (e.g. ``view/true_state``) of ``node``, rate-limited."""

    def __init__(self, node: Node, msg_type: type, topic: str,
                 rate_hz: float = VIEW_FEED_RATE_HZ) -> None:
        """rate_hz: [Hz] at most this many samples a second (wall clock, monotonic)."""
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {rate_hz!r}')
        self.publisher = node.create_publisher(msg_type, topic, VIEW_QOS)
        self.period_ns = round(1e9 / rate_hz)
        self._next_ns = 0

    def due(self) -> bool:
        """Whether the current sample is to be published: a period (wall clock) has passed
        since the last time it was due, and the feed has a subscriber."""
        now = time.monotonic_ns()
        if now < self._next_ns:
            return False
        self._next_ns = now + self.period_ns
        return self.publisher.get_subscription_count() > 0

    def publish(self, data: bytes | Any) -> None:
        """data: the serialized sample (the bytes the node's own topic carries), or the
        message itself."""
        self.publisher.publish(data)
