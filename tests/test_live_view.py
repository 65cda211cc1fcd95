"""The live view as the Foxglove app sees it: ``scripts/start_graph.py --view`` in lockstep,
looked at with a client of the Foxglove WebSocket protocol (``websockets``).

Channels and schemas as advertised; true_state and controller_state decoded with rclpy's
deserializer; the scene drawn at 30 Hz or more; time on simulated time; parameters set
through the nodes (integrator_mode = integral shows in controller_state, mu = -1 refused,
unchanged, with the node's reason as an error status). The viewers' feed the scene is drawn
from publishes nothing while nobody subscribes, and then at most its rate.
"""

from __future__ import annotations

import asyncio
import re
import signal
import statistics
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from pendubot_lab.recording.bag import message_definition
from pendubot_lab.view.client import SUBPROTOCOL, FoxgloveClient
from pendubot_msgs_py.controller_state import parse_controller_state
from pendubot_msgs_py.qos import VIEW_QOS
from pendubot_msgs_py.view_feed import VIEW_FEED_RATE_HZ, ViewFeed

from testkit.processes import spawn
from testkit.rig import SCRIPT, TYPES
from testkit.waiting import wait_until

pytestmark = pytest.mark.graph

RIG_TOPICS = {**TYPES, '/clock': 'rosgraph_msgs/msg/Clock'}


@pytest.fixture
def rig():
    """A lockstep rig with its live view on a free port; yields the view's URL."""
    proc = spawn([sys.executable, str(SCRIPT), '--clock', 'lockstep', '--view', '--view-port',
                  '0', '--quiet', '--disturbance', '-1.6'], stdout=subprocess.PIPE,
                 stderr=subprocess.STDOUT, text=True, bufsize=1)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            found = re.search(r'to Foxglove on (ws://\S+)', line)
            if found:
                break
        else:
            raise AssertionError(f'the view did not start: {lines[-20:]}')
        yield found.group(1)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, ''.join(lines) + out


def states(client: FoxgloveClient, since: int = 0) -> list[dict]:
    return [parse_controller_state(deserialize_message(data, DiagnosticStatus))
            for _, data in client.messages['/controller_state'][since:]]


async def look(url: str) -> None:
    client = FoxgloveClient(url)
    await client.connect()
    try:
        assert client.ws.subprotocol == SUBPROTOCOL
        await client.wait(lambda: set(RIG_TOPICS) | {'/scene'} <= set(client.channels), 30,
                          'the channels')
        assert {'parameters', 'time'} <= set(client.server_info['capabilities'])
        for topic, kind in RIG_TOPICS.items():
            channel = client.channels[topic]
            assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == (
                'cdr', 'ros2msg', kind), topic
            assert channel['schema'] == message_definition(kind), f'{topic}: not the schema ' \
                'the recorder writes'
        assert client.channels['/scene']['schemaName'] == 'foxglove.SceneUpdate'

        await client.subscribe('/true_state', '/controller_state', '/scene')
        await client.wait(lambda: len(client.messages['/true_state']) > 200
                          and len(client.messages['/controller_state']) > 200
                          and len(client.messages['/scene']) > 60, 90, 'messages')
        for log_time, data in client.messages['/true_state'][:50]:
            msg = deserialize_message(data, JointState)  # the bytes as published
            assert list(msg.name) == ['shoulder', 'elbow'] and len(msg.velocity) == 2
            assert log_time == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert {s['mode'] for s in states(client)} == {'conditional'}
        # scene: both arms, drawn at 30 Hz or more (median interval over the wall clock)
        arrivals = client.received['/scene']
        gaps = [b - a for a, b in zip(arrivals, arrivals[1:], strict=False)]
        assert statistics.median(gaps) <= 1 / 30, f'scene at {1 / statistics.median(gaps):.0f} Hz'
        assert b'true_state' in client.messages['/scene'][-1][1]
        assert b'joint_states' in client.messages['/scene'][-1][1]
        # time: simulated time, rising with the samples
        newest = max(t for t, _ in client.messages['/true_state'])
        assert client.times and 0 < client.times[-1] <= newest + 10**9
        assert client.times[-1] < 10**12, 'time is not on the simulated clock'

        values = await client.get_parameters([])
        assert values['pendubot_controller.integrator_mode'] == 'conditional'
        assert values['pendubot_controller.mu'] == 0.25
        assert values['pendubot_sim.clock_mode'] == 'lockstep'
        assert 'pendubot_observer.epsilon' in values

        reply = await client.set_parameter('pendubot_controller.integrator_mode', 'integral')
        assert reply == {'pendubot_controller.integrator_mode': 'integral'}
        seen = len(client.messages['/controller_state'])
        await client.wait(lambda: any(s['mode'] == 'integral' for s in states(client, seen)),
                          30, 'controller_state to say integral')

        reply = await client.set_parameter('pendubot_controller.mu', -1)
        assert reply == {'pendubot_controller.mu': 0.25}, 'a refused value changed'
        errors = [s for s in client.statuses if s['level'] == 2]
        assert errors and 'pendubot_controller.mu' in errors[-1]['message']
        assert 'refused' in errors[-1]['message'] and 'range' in errors[-1]['message']
        assert (await client.get_parameters(['pendubot_controller.mu'])) == {
            'pendubot_controller.mu': 0.25}
    finally:
        await client.close()


def test_foxglove_client_sees_channels_scene_time_and_sets_parameters(rig: str) -> None:
    asyncio.run(look(rig))


def count_due(feed: ViewFeed, seconds: float) -> tuple[int, float]:
    """How often ``feed`` was due, asked as often as a fast loop for about ``seconds``; and
    the seconds that took (monotonic, from before the first question to after the last)."""
    due, start = 0, time.monotonic()
    while time.monotonic() < start + seconds:
        due += feed.due()
    return due, time.monotonic() - start


def test_view_feed_is_silent_without_a_subscriber_and_rate_limited_with_one() -> None:
    context = Context()
    rclpy.init(context=context)
    node = Node('view_feed_test', context=context)
    try:
        feed = ViewFeed(node, JointState, 'view/feed_test')
        assert count_due(feed, 0.3)[0] == 0, 'due with nobody subscribed'
        node.create_subscription(JointState, 'view/feed_test', lambda msg: None, VIEW_QOS)
        assert wait_until(lambda: feed.publisher.get_subscription_count() > 0, 30), \
            'the subscription was never matched'
        due, seconds = count_due(feed, 0.5)
        assert due > 0, 'never due with a subscriber'
        # due times are at least a period apart: at most one more than the periods elapsed
        assert due <= seconds * VIEW_FEED_RATE_HZ + 1
        with pytest.raises(ValueError, match='rate_hz'):
            ViewFeed(node, JointState, 'view/feed_bad', rate_hz=0.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
