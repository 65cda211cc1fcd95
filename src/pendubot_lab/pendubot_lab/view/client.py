"""A small client of the Foxglove WebSocket protocol (``websockets``), as the app speaks it.

Text frames are JSON with an ``op``; binary frames start with an opcode byte: 1 message data
(uint32 subscription id, uint64 log time [ns], payload), 2 time (uint64 [ns]), little endian.
The tests and the view benchmark (``scripts/bench.py view``) look at the live view with it.
"""

from __future__ import annotations

import asyncio
from collections import defaultdict
import itertools
import json
import struct
import time
from typing import Any

import websockets
from websockets.typing import Subprotocol

SUBPROTOCOL = Subprotocol('foxglove.sdk.v1')


class FoxgloveClient:
    """Connects, keeps what the server announced and sent, and sends requests.

    ``channels``: topic -> advertised channel (dict); ``messages``: topic -> [(log time
    [ns], payload bytes)]; ``statuses``: status messages; ``times``: time broadcasts [ns];
    ``parameter_replies``: request id -> parameters.
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self.ws: Any = None
        self.server_info: dict = {}
        self.channels: dict[str, dict] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self.received: dict[str, list[float]] = defaultdict(list)  # wall arrival times
        self.statuses: list[dict] = []
        self.times: list[int] = []
        self.parameter_replies: dict[str, list[dict]] = {}
        self._subscriptions: dict[int, str] = {}
        self._ids = itertools.count(1)
        self._reader: asyncio.Task | None = None

    async def connect(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.ws = await websockets.connect(self.url, subprotocols=[SUBPROTOCOL],
                                                   max_size=None)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.2)
        self._reader = asyncio.create_task(self._read())

    async def close(self) -> None:
        if self._reader is not None:
            self._reader.cancel()
        if self.ws is not None:
            await self.ws.close()

    async def _read(self) -> None:
        async for frame in self.ws:
            if isinstance(frame, bytes):
                if frame[0] == 1:
                    sub, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = self._subscriptions.get(sub)
                    if topic is not None:
                        self.messages[topic].append((log_time, frame[13:]))
                        self.received[topic].append(time.monotonic())
                elif frame[0] == 2:
                    self.times.append(struct.unpack_from('<Q', frame, 1)[0])
                continue
            msg = json.loads(frame)
            op = msg.get('op')
            if op == 'serverInfo':
                self.server_info = msg
            elif op == 'advertise':
                for channel in msg['channels']:
                    self.channels[channel['topic']] = channel
            elif op == 'unadvertise':
                gone = set(msg['channelIds'])
                self.channels = {t: c for t, c in self.channels.items() if c['id'] not in gone}
            elif op == 'status':
                self.statuses.append(msg)
            elif op == 'parameterValues':
                self.parameter_replies[msg.get('id', '')] = msg['parameters']

    async def wait(self, done, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            await asyncio.sleep(0.02)

    async def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sub = next(self._ids)
            self._subscriptions[sub] = topic
            subs.append({'id': sub, 'channelId': self.channels[topic]['id']})
        await self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    async def unsubscribe_all(self) -> None:
        ids, self._subscriptions = list(self._subscriptions), {}
        await self.ws.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': ids}))

    async def get_parameters(self, names: list[str], timeout: float = 30.0) -> dict[str, Any]:
        rid = f'get-{next(self._ids)}'
        await self.ws.send(json.dumps({'op': 'getParameters', 'parameterNames': names,
                                       'id': rid}))
        await self.wait(lambda: rid in self.parameter_replies, timeout, 'parameterValues')
        return {p['name']: p.get('value') for p in self.parameter_replies[rid]}

    async def set_parameter(self, name: str, value: Any, timeout: float = 30.0
                            ) -> dict[str, Any]:
        rid = f'set-{next(self._ids)}'
        await self.ws.send(json.dumps({'op': 'setParameters', 'id': rid,
                                       'parameters': [{'name': name, 'value': value}]}))
        await self.wait(lambda: rid in self.parameter_replies, timeout, 'parameterValues')
        return {p['name']: p.get('value') for p in self.parameter_replies[rid]}
