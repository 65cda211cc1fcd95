"""The live view as the Foxglove app sees it: ``scripts/start_graph.py --view`` in lockstep,
looked at with a client of the Foxglove WebSocket protocol (``websockets``).

Channels and schemas as advertised; true_state and controller_state decoded with rclpy's
deserializer; the scene drawn at 30 Hz or more; time on simulated time; parameters set
through the nodes (integrator_mode = integral shows in controller_state, mu = -1 refused,
unchanged, with the node's reason as an error status).
"""

from __future__ import annotations

import asyncio
from pathlib import Path
import re
import signal
import statistics
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from test_recorder import TYPES

from pendubot_lab.bag import message_definition
from pendubot_lab.view_client import SUBPROTOCOL, FoxgloveClient
from pendubot_msgs_py.controller_state import parse_controller_state

SCRIPT = Path(__file__).resolve().parents[1] / 'scripts' / 'start_graph.py'
RIG_TOPICS = {**TYPES, '/clock': 'rosgraph_msgs/msg/Clock'}


@pytest.fixture
def rig():
    """A lockstep rig with its live view on a free port; yields the view's URL."""
    proc = subprocess.Popen([sys.executable, str(SCRIPT), '--clock', 'lockstep', '--view',
                             '--view-port', '0', '--quiet', '--disturbance', '-1.6'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            bufsize=1)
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
