"""The live view serves the arm's URDF and its frame transforms, so that Foxglove's 3D panel
draws the arm from the URDF: ``/robot_description`` is the URDF the sim publishes (a
``std_msgs/String`` as published, cdr), ``/tf`` the transforms pendubot -> base_link ->
link1 -> link2 (foxglove ``FrameTransforms``) at the estimate's angles, the balanced arm
standing at the target."""

from __future__ import annotations

import asyncio
import math
import re
import signal
import struct
import subprocess
import sys

import pytest
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from pendubot_lab.view.client import FoxgloveClient
from pendubot_model.urdf import urdf_text

from testkit.processes import spawn
from testkit.rig import SCRIPT, domain_id

pytestmark = pytest.mark.graph


def fields(data: bytes) -> list[tuple[int, object]]:
    """(field number, value) of a protobuf message: varints as int, 64-bit as double,
    length-delimited as bytes (what FrameTransforms uses)."""
    out, i = [], 0
    while i < len(data):
        key, i = varint(data, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = varint(data, i)
        elif wire == 1:
            value, i = struct.unpack_from('<d', data, i)[0], i + 8
        elif wire == 2:
            n, i = varint(data, i)
            value, i = data[i:i + n], i + n
        else:
            raise AssertionError(f'wire type {wire}')
        out.append((number, value))
    return out


def varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


def transform(data: bytes) -> tuple[str, str, tuple[float, ...], tuple[float, ...]]:
    """(parent, child, translation (3,), rotation (x, y, z, w)) of a FrameTransform."""
    f = dict(fields(data))
    vector = dict(fields(f.get(4, b'')))
    quat = dict(fields(f.get(5, b'')))
    return (f[2].decode(), f[3].decode(), tuple(vector.get(k, 0.0) for k in (1, 2, 3)),
            tuple(quat.get(k, 0.0) for k in (1, 2, 3, 4)))


@pytest.fixture
def view_url():
    proc = spawn([sys.executable, str(SCRIPT), '--clock', 'lockstep', '--view', '--view-port',
                  '0', '--quiet', '--disturbance', '-1.6', '--domain-id', str(domain_id())],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        found = re.search(r'to Foxglove on (ws://\S+)', line)
        if found:
            break
    else:
        raise AssertionError(f'the view did not start: {lines[-20:]}')
    try:
        yield found.group(1)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)


async def look(url: str) -> None:
    client = FoxgloveClient(url)
    await client.connect()
    try:
        await client.wait(lambda: {'/robot_description', '/tf'} <= set(client.channels), 30,
                          'the channels')
        assert client.channels['/robot_description']['schemaName'] == 'std_msgs/msg/String'
        assert client.channels['/tf']['schemaName'] == 'foxglove.FrameTransforms'
        await client.subscribe('/robot_description', '/tf')
        await client.wait(lambda: client.messages['/robot_description']
                          and len(client.messages['/tf']) > 80, 90, 'the URDF and transforms')
        _, data = client.messages['/robot_description'][-1]
        assert deserialize_message(data, String).data == urdf_text()
        _, newest = client.messages['/tf'][-1]
        frames = [transform(t) for n, t in fields(newest) if n == 1]
        assert [(p, c) for p, c, _, _ in frames] == [('pendubot', 'base_link'),
                                                     ('base_link', 'link1'), ('link1', 'link2')]
        (_, _, _, shoulder), (_, _, elbow_at, elbow) = frames[1:]
        assert shoulder[0] == pytest.approx(shoulder[3]) and shoulder[1] == pytest.approx(
            -shoulder[2])  # the shoulder's roll of pi/2, then q1 about its axis
        assert elbow[:2] == (0.0, 0.0) and elbow_at[0] > 0.1
        q1 = 2 * math.atan2(shoulder[2], shoulder[3])
        q2 = 2 * math.atan2(elbow[2], elbow[3])
        tilt = math.remainder(q1 + q2 - math.pi / 2, 2 * math.pi)  # link 2 from upright
        assert abs(tilt) < 0.3, (q1, q2)
    finally:
        await client.close()


def test_the_view_serves_the_urdf_and_the_transforms_it_is_drawn_with(view_url: str) -> None:
    asyncio.run(look(view_url))
