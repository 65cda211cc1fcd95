"""A node's record feed: its own messages of the sample topics, a batch at a time, for
lockstep recorders.

A recorder that subscribes to the five sample topics costs every lockstep step five more
deliveries to another process, which on this project's 2-core machine took the nodes
100-200 us of CPU a step each and held the loop to 0.6-0.7 of its pace without a
recorder. So each lab node also offers what it publishes on ``record_feed``
(``std_msgs/UInt8MultiArray``, `RECORD_QOS`): while the feed has a subscriber, every
message the node publishes on a sample topic goes into the node's next feed message too,
with its topic, its publication sequence number (the count of the node's messages on that
topic, 1 first, as the DDS writer numbers them), its publish time and its sample time; the
node sends the batch once it holds `FEED_BATCH` messages, every `FEED_PERIOD` seconds
(wall clock) in any case, and when it stops. One delivery then carries several steps'
messages. A recorder with ``sim_time`` (lockstep) takes a topic from the feed of the node
that publishes it (`pendubot_lab.recording.recorder`); the topics themselves are published
as always.

The feed message's ``data`` is a run of records, each ``name length (uint8), topic name
(UTF-8), data length (uint32), sequence (uint64), publish time [ns] (int64), sample time [ns]
(int64), the message's serialized bytes``, little endian; its ``layout`` is empty.
"""

from __future__ import annotations

from collections.abc import Iterator
import struct
import time

from rclpy.node import Node
from std_msgs.msg import UInt8MultiArray

from .names import RECORD_FEED_TOPIC
from .node_tools import WALL_CLOCK
from .qos import RECORD_QOS
from .validation import MessageError
from .wire import CDR_LE

#: A node sends its feed once it holds this many messages (a few lockstep steps' worth;
#: the sim's ``recorder_window`` is at least 16 steps).
FEED_BATCH = 16
#: [s] wall clock: a feed holding any message sends it at least this often.
FEED_PERIOD = 0.01

_RECORD = struct.Struct('<IQqq')  # data length, sequence, publish time, sample time
#: The feed message before its data: CDR header, no layout dimensions, data offset 0, then
#: the data's length.
_FEED_HEAD = struct.Struct('<4sIII')


def encode_record(topic: str, data: bytes, sequence: int, publish_ns: int,
                  stamp_ns: int) -> bytes:
    """One record of a feed (module docstring): ``topic`` (relative name), the message's
    serialized ``data``, its ``sequence`` number, ``publish_ns`` and ``stamp_ns`` [ns]."""
    name = topic.encode()
    return bytes((len(name),)) + name + _RECORD.pack(len(data), sequence, publish_ns,
                                                     stamp_ns) + data


def encode_feed(records: list[bytes]) -> bytes:
    """The serialized ``record_feed`` message (``std_msgs/UInt8MultiArray``) of
    ``records`` (`encode_record`)."""
    data = b''.join(records)
    return _FEED_HEAD.pack(CDR_LE, 0, 0, len(data)) + data


def decode_feed(message: bytes) -> Iterator[tuple[str, bytes, int, int, int]]:
    """The records of serialized ``record_feed`` bytes: ``(topic, data, sequence,
    publish_ns, stamp_ns)`` each, in order. MessageError for bytes that are no feed of this
    layout (another sender's layout, a record cut short)."""
    if len(message) < _FEED_HEAD.size:
        raise MessageError(f'record_feed: {len(message)} bytes are no feed')
    head, dims, _offset, size = _FEED_HEAD.unpack_from(message)
    # the encapsulation's options may count padding that the middleware added at the end
    padding = len(message) - _FEED_HEAD.size - size
    if head[:2] != CDR_LE[:2] or dims != 0 or not 0 <= padding < 4:
        raise MessageError('record_feed: not a feed of the lab nodes (layout, byte order or '
                           'length)')
    at, end = _FEED_HEAD.size, _FEED_HEAD.size + size
    while at < end:
        n = message[at]
        start = at + 1 + n + _RECORD.size
        if start > end:
            raise MessageError('record_feed: a record cut short')
        topic = message[at + 1:at + 1 + n].decode()
        length, sequence, publish_ns, stamp_ns = _RECORD.unpack_from(message, at + 1 + n)
        at = start + length
        if at > end:
            raise MessageError(f'record_feed: the {topic} record cut short')
        yield topic, message[start:at], sequence, publish_ns, stamp_ns


class RecordFeed:
    """A node's ``record_feed`` publisher and the batch it is filling (module docstring).

    Call `published` after every publish on a sample topic, with the serialized message
    (whether or not the feed is `active`: it counts the sequence numbers); `active` says
    whether a recorder listens (the node then builds and publishes a message that nobody
    else reads, e.g. ``true_state``, so that the recording holds it). `close` sends what is
    left.
    """

    def __init__(self, node: Node, batch: int = FEED_BATCH,
                 period: float = FEED_PERIOD) -> None:
        """batch: messages per feed message at most; period: [s] wall clock between sends."""
        self.publisher = node.create_publisher(UInt8MultiArray, RECORD_FEED_TOPIC, RECORD_QOS)
        self.batch = batch
        self._records: list[bytes] = []
        self._sequences: dict[str, int] = {}
        # runs only while records wait: a feed nobody reads costs its node no callback
        self._timer = node.create_timer(period, self.flush, clock=WALL_CLOCK)
        self._timer.cancel()

    def active(self) -> bool:
        """Whether a recorder subscribes to the feed."""
        return self.publisher.get_subscription_count() > 0

    def published(self, topic: str, data: bytes, stamp_ns: int, active: bool) -> None:
        """The node published ``data`` (serialized) on ``topic`` for the sample at
        ``stamp_ns`` [ns]; ``active``: what `active` said for this sample."""
        sequence = self._sequences.get(topic, 0) + 1
        self._sequences[topic] = sequence
        if not active:
            return
        if not self._records:
            self._timer.reset()
        self._records.append(encode_record(topic, data, sequence, time.time_ns(), stamp_ns))
        if len(self._records) >= self.batch:
            self.flush()

    def flush(self) -> None:
        """Send the records held, if any."""
        self._timer.cancel()
        if self._records:
            records, self._records = self._records, []
            self.publisher.publish(encode_feed(records))

    def close(self) -> None:
        """Send what is left (call before the node is destroyed)."""
        self.flush()

