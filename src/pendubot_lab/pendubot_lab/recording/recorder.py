"""The recorder node: the lab's topics into a `pendubot_lab.recording.bag_writer` writer.

`Recorder` is the node: it subscribes to `RECORDED_TOPICS` with ``RECORD_QOS`` as raw
(serialised) messages, so nothing is decoded while recording. The recorder joins in stages
(see `Recorder`) and subscribes to ``true_state`` last; once every sample topic is matched
it reports on ``recorder_progress`` the newest sample time up to which it has taken every
sample topic's message (`Recorder.complete_through_ns`). A
lockstep sim waits for ``wait_for_recorders`` such recorders before step 0 and never runs
more than ``recorder_window`` steps ahead of the slowest, so a lockstep recording is
complete from the step the recorder joined (step 0 when waited for), however slow the
recorder. In real time nothing waits for it: a message it lost is counted per topic (from
the gaps in its writer's sequence numbers) in ``lost``, in its ``/diagnostics`` (WARN),
and in the recording's metadata (``lost_messages.<topic>``). With ``sim_time`` (lockstep)
the log times are simulated time, so a replay runs at the recorded pace.

Reading a recording back and its CSV export are `pendubot_lab.recording.reading`.
"""


from __future__ import annotations

from collections.abc import Callable
import os
import time
from typing import Any
import uuid

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, UInt8MultiArray

from pendubot_lab.recording.bag import type_name
from pendubot_lab.recording.bag_writer import McapRecordWriter
from pendubot_lab.recording.reading import SAMPLE_TOPICS
from pendubot_msgs_py.diagnostics import Diagnostics
from pendubot_msgs_py.names import (
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    RECORD_FEED_TOPIC,
    RECORDER_PROGRESS_TOPIC,
    TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.qos import (
    DIAGNOSTICS_QOS,
    LOOP_WRITER_QOS,
    RECORD_QOS,
    RECORDER_PROGRESS_QOS,
)
from pendubot_msgs_py.record_feed import decode_feed
from pendubot_msgs_py.stamps import split_stamp_ns
from pendubot_msgs_py.validation import MessageError
from pendubot_msgs_py.wire import encode_header, header_stamp_ns

#: (topic, message type) recorded by default; ``true_state`` last (see the module docstring).
RECORDED_TOPICS: tuple[tuple[str, type], ...] = (
    (ENCODERS_TOPIC, JointState),
    (JOINT_STATES_TOPIC, JointState),
    (MOTOR_VOLTAGE_TOPIC, Float64),
    (CONTROLLER_STATE_TOPIC, DiagnosticStatus),
    (DIAGNOSTICS_TOPIC, DiagnosticArray),
    (TRUE_STATE_TOPIC, JointState),
)
#: The QoS each topic's publishers offer in the lab's nodes (recorded when the recorder
#: subscribes before any publisher is discovered).
INTERFACE_QOS = {ENCODERS_TOPIC: LOOP_WRITER_QOS, JOINT_STATES_TOPIC: LOOP_WRITER_QOS,
                 MOTOR_VOLTAGE_TOPIC: LOOP_WRITER_QOS, CONTROLLER_STATE_TOPIC: RECORD_QOS,
                 TRUE_STATE_TOPIC: RECORD_QOS, DIAGNOSTICS_TOPIC: DIAGNOSTICS_QOS}


#: A recorder reports its progress after a take (`Recorder.drain`) that brought it this many
#: ``true_state`` samples or more since its last report (the sim's ``recorder_window`` is at
#: least twice this)...
PROGRESS_EVERY = 8
#: ... and every this many seconds (wall clock) in any case, so that a sim can tell a
#: recorder that waits from one that is gone.
PROGRESS_HEARTBEAT = 0.1
#: [s] wall clock between two takes of every waiting message (`Recorder.drain`).
DRAIN_PERIOD = 0.005
#: The most messages of one topic taken at once (the rest wait for the next take).
MAX_TAKE = 2000
#: Messages lost are counted on these topics (each has one publisher in the lab).
COUNTED_TOPICS = frozenset(SAMPLE_TOPICS) | {CONTROLLER_STATE_TOPIC}


def metadata_key(topic: str) -> str:
    """The recording metadata key of the messages lost on ``topic``."""
    return f"lost_messages.{topic.lstrip('/')}"


# ----------------------------------------------------------------------------- the node
class Recorder(Node):
    """Records ``topics`` (relative names resolve in the node's namespace) to ``writer``.

    ``counts`` holds the number of messages per topic (keys as given in ``topics``), ``lost``
    the number lost (gaps in the publisher's sequence numbers, `COUNTED_TOPICS`);
    ``first_stamp_ns``/``last_stamp_ns`` the ``true_state`` stamps seen. Destroying the node
    writes ``lost`` to the recording's metadata.

    Subscribing to a loop topic makes the recorder count as a reader of it, and the lab's
    nodes start (lockstep sim) or stop holding an answer (observer, controller) once a
    topic has any reader: were the recorder matched before the graph's own reader, an
    answer could go to the recorder only. So it joins in stages: first the topics outside
    the loop; ``gate_delays[0]`` seconds after the loop (``encoders``, ``joint_states``,
    ``motor_voltage``) shows its own readers and writers, the loop topics (the delay lets
    the graph's own discovery finish: 1 s was measured to be too short about once in 12
    starts, 3 s never failed in 36); ``gate_delays[1]`` seconds after every one of those has
    a writer, ``true_state``, which a lockstep sim may wait for. After ``gate_timeout``
    seconds (wall clock) it subscribes to whatever is left regardless.

    Its subscriptions belong to a second node that no executor spins: a timer takes every
    waiting message of every topic each `DRAIN_PERIOD` (with its message info, the
    sequence numbers that count losses), at a fraction of an executor's cost per message.
    Spin the recorder with any executor.

    ``sim_time`` (lockstep; ``use_feeds``, the default): once the loop is discovered, each
    sample topic whose publishers all publish ``record_feed`` (the lab's nodes) is taken
    from there instead of being subscribed (`pendubot_msgs_py.record_feed`): the same
    messages, bytes, sequence numbers and sample times, a batch of them per delivery, so
    that the loop's nodes serve the recorder a few times in 16 steps rather than five times
    a step; a topic of another node (a controller of one's own) is subscribed as before.
    A message from a feed is logged at the sample time it carries (a command: that of the
    estimate it answers). Otherwise, with ``sim_time``, a ``JointState`` sample is logged at
    its stamp (its sample time), any other message at the newest sample time taken, the sim's
    ``/clock`` time (it publishes ``/clock`` with each ``encoders`` sample, of the same
    time), as ``ros2 bag record --use-sim-time`` logs on the ``/clock`` time; so ``/clock``
    itself is not subscribed, one reader fewer for the sim to serve every step. Without
    ``sim_time``, at the time the message was received (wall clock). Each channel
    records the QoS its publishers offer when it is subscribed (`INTERFACE_QOS` when none is
    discovered yet).
    """

    LOOP_TOPICS = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC)

    def __init__(self, writer: McapRecordWriter, namespace: str = '',
                 topics: tuple[tuple[str, type], ...] = RECORDED_TOPICS,
                 gate_timeout: float = 15.0, gate_delays: tuple[float, float] = (3.0, 0.3),
                 sim_time: bool = False, use_feeds: bool = True, **node_kw: Any) -> None:
        super().__init__('pendubot_recorder', namespace=namespace or None, **node_kw)
        self.writer = writer
        self.counts = {topic: 0 for topic, _ in topics}
        self.lost = {topic: 0 for topic, _ in topics if topic in COUNTED_TOPICS}
        self._last_sequence: dict[str, int] = {}
        #: Unique per recorder: its name, process and a random part.
        self.recorder_id = (f'{self.get_fully_qualified_name()}#{os.getpid()}#'
                            f'{uuid.uuid4().hex[:8]}')
        self._progress_pub: Publisher | None = None
        self._since_report = 0
        #: newest stamp [ns] taken per JointState topic (None: none yet)
        self.newest_stamp_ns: dict[str, int | None] = {
            t: None for t, m in topics if m is JointState}
        self.diagnostics = Diagnostics(self, task='recording')
        self.create_timer(1.0, self._publish_diagnostics)
        self.first_stamp_ns: int | None = None
        self.last_stamp_ns: int | None = None
        self.sim_time_ns = 0 if sim_time else None
        self._reader = Node('pendubot_recorder_reader', namespace=namespace or None,
                            context=self.context)
        self._takers: list[tuple[Subscription, Callable[[bytes, dict], None]]] = []
        #: the subscription each topic comes from (its own, or the feed)
        self._sources: dict[str, Subscription] = {}
        # lockstep: the sample topics from the nodes' record feeds (the class docstring)
        self._use_feeds = sim_time and use_feeds
        self._feed: Subscription | None = None
        self._fed: dict[str, Callable[[bytes, int | None, int | None, int | None, int],
                                      None]] = {}
        self._feeders = 0  # nodes publishing record_feed when it was subscribed
        self.feed_errors = 0  # feed messages of another layout (dropped)
        first = 1 if self._use_feeds else 0  # with feeds, sample topics once discovered
        stage = {t: 2 if t == TRUE_STATE_TOPIC else 1 if t in self.LOOP_TOPICS
                 else first if t in COUNTED_TOPICS else 0 for t, _ in topics}
        self._stages = [[(t, m) for t, m in topics if stage[t] == k] for k in range(3)]
        self._subs: list[Subscription] = []
        self._stage = 0
        self._next_stage()
        self._gate_start = time.monotonic()
        self._ready_since: float | None = None
        self._gate_timeout, self._gate_delays = gate_timeout, gate_delays
        self._gate_timer = self.create_timer(0.02, self._open_gate)
        self.create_timer(DRAIN_PERIOD, self.drain)
        self.create_timer(PROGRESS_HEARTBEAT, self.report_progress)
        self.create_timer(max(writer.flush_interval / 2, 0.01), writer.maybe_flush)

    def drain(self) -> None:
        """Take every message waiting in the subscriptions, topic by topic, each in order;
        then report the progress if `PROGRESS_EVERY` samples have come since the last."""
        for sub, handle_message in self._takers:
            with sub.handle:
                take, msg_type = sub.handle.take_message, sub.msg_type
                for _ in range(MAX_TAKE):
                    taken = take(msg_type, True)
                    if taken is None:
                        break
                    handle_message(*taken)
        if self._since_report >= PROGRESS_EVERY:
            self.report_progress()

    def offered_qos(self, topic: str) -> list[QoSProfile]:
        """The QoS profiles the publishers of ``topic`` offer (`INTERFACE_QOS` if none)."""
        infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
        return [i.qos_profile for i in infos] or [INTERFACE_QOS.get(topic, RECORD_QOS)]

    def _channel(self, topic: str, msg_type: type) -> Callable[[bytes, int | None, int | None,
                                                                int | None, int], None]:
        """The channel of ``topic`` and the function that records one of its messages:
        ``(data, stamp_ns, received_ns, publish_ns, sequence)``, the sample time (None: a
        message of no sample) and the receive and publish times [ns] (None: not known)."""
        channel = self.writer.add_channel(self.resolve_topic_name(topic), type_name(msg_type),
                                          self.offered_qos(topic))
        on_true_state = topic == TRUE_STATE_TOPIC
        stamped = msg_type is JointState
        counted = topic in self.lost
        write, counts, newest = self.writer.write, self.counts, self.newest_stamp_ns

        def record(data: bytes, stamp: int | None, received_ns: int | None,
                   publish_ns: int | None, sequence: int) -> None:
            if stamp is not None and topic in newest:
                newest[topic] = stamp
            if self.sim_time_ns is None:
                log_time = received_ns or time.time_ns()
            elif stamp is not None:  # a sample: logged at its sample time
                log_time = stamp
                if stamped and stamp > self.sim_time_ns:
                    self.sim_time_ns = stamp
            else:
                log_time = self.sim_time_ns
            write(channel, data, log_time, publish_ns, sequence)
            counts[topic] += 1
            if counted:
                self._count_lost(topic, sequence)
            if on_true_state and stamp is not None:
                self.last_stamp_ns = stamp
                if self.first_stamp_ns is None:
                    self.first_stamp_ns = stamp
                self._since_report += 1

        return record

    def _subscribe(self, topic: str, msg_type: type) -> Subscription:
        record = self._channel(topic, msg_type)
        stamped = msg_type is JointState

        def callback(data: bytes, info: dict) -> None:
            record(data, header_stamp_ns(data) if stamped else None,
                   info.get('received_timestamp'), info.get('source_timestamp') or None,
                   info.get('publication_sequence_number') or 0)

        sub = self._reader.create_subscription(msg_type, topic, lambda *_: None, RECORD_QOS,
                                               raw=True)
        self._takers.append((sub, callback))
        self._sources[topic] = sub
        return sub

    def fed_topics(self, topics: list[tuple[str, type]]) -> list[tuple[str, type]]:
        """Those of ``topics`` whose every publisher (at least one) is a node that also
        publishes ``record_feed``: the lab's nodes, which offer their sample topics there."""
        def nodes(topic: str) -> set[tuple[str, str]]:
            return {(i.node_namespace, i.node_name) for i in
                    self.get_publishers_info_by_topic(self.resolve_topic_name(topic))}

        feeders = nodes(RECORD_FEED_TOPIC)
        return [(t, m) for t, m in topics if (found := nodes(t)) and found <= feeders]

    def _subscribe_feed(self, topics: list[tuple[str, type]]) -> None:
        """Take ``topics`` from the nodes' ``record_feed`` (one subscription for all)."""
        records = {t: self._channel(t, m) for t, m in topics}
        if self._feed is None:
            self._feed = self._reader.create_subscription(
                UInt8MultiArray, RECORD_FEED_TOPIC, lambda *_: None, RECORD_QOS, raw=True)
            self._takers.append((self._feed, self._on_feed))
        self._fed.update(records)
        for topic in records:
            self._sources[topic] = self._feed
            self.newest_stamp_ns[topic] = None  # each fed topic's messages carry their step
        self._feeders = max(self._feeders, len({
            (i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(
                self.resolve_topic_name(RECORD_FEED_TOPIC))}))

    def _on_feed(self, data: bytes, info: dict) -> None:
        """A node's batch: record the messages of the topics taken from feeds."""
        received = info.get('received_timestamp')
        try:
            for topic, message, sequence, publish_ns, stamp_ns in decode_feed(data):
                record = self._fed.get(topic)
                if record is not None:
                    record(message, stamp_ns if stamp_ns >= 0 else None, received, publish_ns,
                           sequence)
        except MessageError:
            self.feed_errors += 1

    def _next_stage(self) -> None:
        topics = self._stages[self._stage]
        if self._use_feeds and self._stage == 1:  # the graph is discovered: who feeds what
            waiting = [tm for stage in self._stages[1:] for tm in stage]
            fed = self.fed_topics(waiting)
            if fed:
                self._subscribe_feed(fed)
            self._stages[2] = [tm for tm in self._stages[2] if tm not in fed]
            topics = [tm for tm in topics if tm not in fed]
        self._subs += [self._subscribe(t, m) for t, m in topics]
        self._stage += 1
        self._ready_since = None

    def _stage_ready(self) -> bool:
        """Whether the condition for subscribing the next stage holds (class docstring)."""
        loop = [self.resolve_topic_name(t) for t in self.LOOP_TOPICS]
        if self._stage == 1:
            return all(self.count_subscribers(n) and self.count_publishers(n) for n in loop)
        fed = self._feed is None or self._feed.get_publisher_count() >= self._feeders
        return fed and all(s.get_publisher_count() for s in self._subs
                           if s.topic_name.rsplit('/', 1)[-1] in SAMPLE_TOPICS)

    def _open_gate(self) -> None:
        now = time.monotonic()
        if self._ready_since is None and self._stage_ready():
            self._ready_since = now
        if now - self._gate_start > self._gate_timeout:
            while self._stage < len(self._stages):
                self._next_stage()
        elif (self._ready_since is not None
              and now - self._ready_since >= self._gate_delays[self._stage - 1]):
            self._next_stage()
        if self._stage == len(self._stages) and (
                now - self._gate_start > self._gate_timeout or self._stage_ready()):
            self._gate_timer.cancel()
            self._progress_pub = self.create_publisher(Header, RECORDER_PROGRESS_TOPIC,
                                                       RECORDER_PROGRESS_QOS)
            self.report_progress()

    def _count_lost(self, topic: str, sequence: int) -> None:
        """Count the messages skipped before ``sequence`` (a publisher's sequence number;
        one lower than the last seen: a new publisher, e.g. a restarted node)."""
        last = self._last_sequence.get(topic)
        if last is not None and sequence > last + 1:
            self.lost[topic] += sequence - last - 1
        self._last_sequence[topic] = sequence

    def complete_through_ns(self) -> int | None:
        """The newest sample time [ns] up to which every JointState topic's message has been
        taken (None until each one that has a publisher has one). `drain` takes every topic
        each time, so the other topics keep up with these."""
        published = {t for t, s in self._sources.items() if s.get_publisher_count()}
        stamps = [v for t, v in self.newest_stamp_ns.items() if v is not None or t in published]
        known = [v for v in stamps if v is not None]
        return min(known) if known and len(known) == len(stamps) else None

    def report_progress(self) -> None:
        """Tell a lockstep sim how far the recording is complete (once joined)."""
        if self._progress_pub is None:
            return
        self._since_report = 0
        complete = self.complete_through_ns()
        # none yet (sec -1): everything from the current step on
        sec, nanosec = (-1, 0) if complete is None else split_stamp_ns(complete)
        self._progress_pub.publish(encode_header(sec, nanosec, self.recorder_id))

    def _publish_diagnostics(self) -> None:
        self.diagnostics.publish(
            'recording' if self._progress_pub is not None else 'joining',
            {'messages': self.writer.message_count,
             **{f"lost_{t.lstrip('/')}": n for t, n in self.lost.items()}})

    def destroy_node(self) -> None:
        """Leave the rig; the messages lost go to the recording's metadata."""
        self.drain()
        self.writer.update_metadata({metadata_key(t): n for t, n in self.lost.items()})
        self._reader.destroy_node()
        super().destroy_node()

    def sim_time(self) -> float:
        """Seconds from the first ``true_state`` stamp recorded to `complete_through_ns`."""
        complete = self.complete_through_ns()
        if self.first_stamp_ns is None or complete is None:
            return 0.0
        return max(0, complete - self.first_stamp_ns) * 1e-9
