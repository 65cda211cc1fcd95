"""The live view: a running rig served to Foxglove over its WebSocket protocol.

`LiveView` is a node that runs a foxglove-sdk WebSocket server (subprotocol
``foxglove.sdk.v1``) with

- one channel per rig topic (`VIEW_TOPICS`, names fully qualified as the recorder writes
  them), ``cdr`` encoding and a ``ros2msg`` schema with the text the recorder writes
  (`pendubot_lab.recording.bag.message_definition`): the messages are forwarded as the bytes that
  were published (raw subscriptions), never decoded or encoded again;
- the 3D scene ``<namespace>/scene`` (foxglove ``SceneUpdate``), drawn `SCENE_RATE_HZ` times
  a second (wall clock): the arm from the true state and, beside it, from the estimate, read
  from the viewers' feeds ``view/true_state`` and ``view/joint_states`` (`SCENE_FEEDS`); see
  `pendubot_lab.view.scene`;
- the parameters capability: the three nodes' parameters as ``<node>.<parameter>`` (e.g.
  ``pendubot_controller.integrator_mode``), read and set through each node's parameter
  services (`RigParameters`); a refused value stays as it was and the node's reason comes
  back as an error status;
- the time capability: the newest sample time seen (``/clock`` or a sample stamp), so in
  lockstep the view runs on simulated time;
- the arm's URDF on ``<namespace>/robot_description`` (``std_msgs/String``, as the sim
  publishes it, sent again each second while watched) and its frame transforms on
  ``<namespace>/tf`` (foxglove ``FrameTransforms``), drawn with the scene from the
  estimate's angles (`scene.arm_transforms`): Foxglove's 3D panel draws the arm from them.

The view's Python work is bounded by the wall clock, not by the loop's rate (thousands of
steps a second in lockstep; DDS still receives every sample, see docs/performance.md): its
rig subscriptions live on a second node that no executor spins (`reader`), so no callback
runs per message; each is a best-effort, keep-last-1 reader (`POLL_QOS`) whose history DDS
keeps at the newest sample, and a wall-clock timer takes that
sample `DEFAULT_MAX_RATE` times a second (``--max-rate``; 0: every message, drained from a
deeper history at `DRAIN_RATE_HZ`) and forwards it, the bytes as published, with its log
time (the sample's stamp, else the newest ``/clock`` or stamp seen).

``true_state``, ``joint_states`` and ``controller_state`` come from the feeds the sim, the
observer and the controller publish for viewers (`pendubot_msgs_py.view_feed`: the same
bytes, at most `VIEW_FEED_RATE_HZ` samples a wall-clock second, only while someone
subscribes), unless ``max_rate`` asks for more (or 0, every message): then from the rig
topics themselves. So neither the scene nor a plot of them makes the sim build
``true_state`` or the controller ``controller_state`` per step, or DDS deliver every sample
of them to the view. Topics only the scene needs are taken when the scene is drawn.
``/diagnostics`` (a few messages a second, every one of which matters) keeps a callback on
the spun node. Nothing is subscribed that no client looks at: a topic is subscribed while a
client subscribes to its channel (the scene needs the two feeds). A loop topic or
``true_state`` is subscribed only once the sim reports a step after step 0 (the loop has
answered): a lockstep sim and the nodes that hold their answers count the readers of those
topics at start-up (see `recorder.Recorder`), and an answer held for the first reader could
go to the view. The feeds are counted by nobody.
"""

from __future__ import annotations

from collections import Counter
from functools import partial
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import foxglove
from foxglove import Channel, Schema, StatusLevel
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import SceneUpdate
from foxglove.websocket import Capability
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from pendubot_lab.recording.bag import message_definition, type_hash, type_name
from pendubot_lab.recording.recorder import RECORDED_TOPICS
from pendubot_lab.view.listener import ViewListener
from pendubot_lab.view.rig_parameters import RigParameters, rig_prefix
from pendubot_lab.view.scene import (
    ESTIMATE_COLOR,
    ESTIMATE_OFFSET,
    TRUE_COLOR,
    arm_entity,
    arm_transforms,
)
from pendubot_msgs_py.diagnostics import status_node
from pendubot_msgs_py.names import (
    CLOCK_TOPIC,
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    SIM_NODE,
    TRUE_STATE_TOPIC,
    VIEW_CONTROLLER_STATE_TOPIC,
    VIEW_JOINT_STATES_TOPIC,
    VIEW_TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.node_tools import WALL_CLOCK, never_called, take_serialized
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS, POLL_QOS, ROBOT_DESCRIPTION_QOS
from pendubot_msgs_py.validation import MessageError
from pendubot_msgs_py.view_feed import VIEW_FEED_RATE_HZ
from pendubot_msgs_py.wire import decode_joint_states, header_stamp_ns

#: Rig topics served as channels: the recorded ones and ``/clock``.
VIEW_TOPICS: tuple[tuple[str, type], ...] = (*RECORDED_TOPICS, (CLOCK_TOPIC, Clock))
#: Topics the lab's nodes count the readers of at start-up (see the module docstring).
GATED_TOPICS = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC, TRUE_STATE_TOPIC)
#: Topics stamped with their sample time: while one is read, ``/clock`` is read only if watched.
STAMPED_TOPICS = (ENCODERS_TOPIC, JOINT_STATES_TOPIC, TRUE_STATE_TOPIC)
#: The viewers' feeds and the rig topic each thins out (and stands in for, see the module
#: docstring).
FEEDS = {VIEW_TRUE_STATE_TOPIC: TRUE_STATE_TOPIC, VIEW_JOINT_STATES_TOPIC: JOINT_STATES_TOPIC,
         VIEW_CONTROLLER_STATE_TOPIC: CONTROLLER_STATE_TOPIC}
#: The feeds the scene is drawn from (``sensor_msgs/JointState``, stamped).
SCENE_FEEDS = (VIEW_TRUE_STATE_TOPIC, VIEW_JOINT_STATES_TOPIC)
#: The readers with ``max_rate`` 0 (every message), drained `DRAIN_RATE_HZ` times a second.
DRAIN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
#: [Hz] each watched topic is polled this often by default (wall clock), its newest sample
#: sent on: plots at 200 samples a second whatever the loop's rate (``scripts/bench.py view``).
DEFAULT_MAX_RATE = 200.0
#: [Hz] with ``max_rate`` 0 the readers are drained this often.
DRAIN_RATE_HZ = 100.0
#: Niceness the view process adds to its own: on a busy machine the loop's nodes get the CPU
#: before the view (whose scene and plots can wait a few milliseconds).
VIEW_NICENESS = 10
#: The WebSocket port the view serves on by default (Foxglove's own default).
DEFAULT_PORT = 8765
#: [Hz] the 3D scene is drawn this often (wall clock).
SCENE_RATE_HZ = 40.0


class LiveView(Node):
    """Serves the rig in ``namespace`` on ``host:port`` (see the module docstring).

    Spin it in one thread: the server's parameter callbacks wait for the answers of the
    nodes' parameter services, which that spinning delivers.
    """

    def __init__(self, namespace: str = '', port: int = DEFAULT_PORT, host: str = '127.0.0.1',
                 max_rate: float = DEFAULT_MAX_RATE, **node_kw: Any) -> None:
        """max_rate: [Hz] how often each watched topic is polled, its newest sample sent to
        the clients (wall clock; 0: every message)."""
        super().__init__('pendubot_view', namespace=namespace or None, **node_kw)
        self.rig_namespace = namespace
        self.drain = max_rate <= 0
        #: feed (fully qualified) -> the channel of the rig topic it thins out
        self._feeds = {self.resolve_topic_name(feed): self.resolve_topic_name(topic)
                       for feed, topic in FEEDS.items()}
        #: channel -> the ROS topic it is read from, where that is a feed
        self._source = {} if self.drain or max_rate > VIEW_FEED_RATE_HZ else {
            channel: feed for feed, channel in self._feeds.items()}
        self._scene_feeds = {self.resolve_topic_name(feed) for feed in SCENE_FEEDS}
        #: the ROS topics whose samples carry their sample time
        self._stamped = {self.resolve_topic_name(t) for t in STAMPED_TOPICS} | self._scene_feeds
        #: the rig subscriptions' node: never spun, its readers are polled (module docstring)
        self.reader = Node('pendubot_view_reader', namespace=namespace or None,
                           context=self.context)
        self.fox = foxglove.Context()
        self.channels: dict[str, tuple[Channel, str, type]] = {}
        for topic, msg_type in VIEW_TOPICS:
            name = self._resolve(topic)
            kind = type_name(msg_type)
            schema = Schema(name=kind, encoding='ros2msg',
                            data=message_definition(kind).encode())
            channel = Channel(name, schema=schema, message_encoding='cdr', context=self.fox,
                              metadata={'topic_type_hash': type_hash(kind)})
            self.channels[name] = (channel, topic, msg_type)
        self.scene_topic = f'{rig_prefix(namespace)}/scene'
        self.scene = SceneUpdateChannel(self.scene_topic, context=self.fox)
        self.tf_topic = f'{rig_prefix(namespace)}/tf'
        self.tf = FrameTransformsChannel(self.tf_topic, context=self.fox)
        kind = type_name(String)
        self.description = Channel(
            self.resolve_topic_name(ROBOT_DESCRIPTION_TOPIC), message_encoding='cdr',
            schema=Schema(name=kind, encoding='ros2msg', data=message_definition(kind).encode()),
            context=self.fox, metadata={'topic_type_hash': type_hash(kind)})
        self.urdf: bytes | None = None  # robot_description as the sim published it
        self.create_subscription(String, ROBOT_DESCRIPTION_TOPIC, self._on_description,
                                 ROBOT_DESCRIPTION_QOS, raw=True)
        self.create_timer(1.0, self._send_description, clock=WALL_CLOCK)
        self._lock = threading.Lock()
        self._client_subs: Counter[str] = Counter()  # channel topic -> client subscriptions
        self._ros_subs: dict[str, Any] = {}  # ROS topic -> its subscription on `reader`
        self._forwarded: list[str] = []  # ROS topics sent to clients, /clock first
        self._scene_only: list[str] = []  # feeds taken only for the scene
        self.loop_running = False
        self.sim_time_ns = 0
        self.newest: dict[str, bytes] = {}  # true_state / joint_states bytes for the scene
        self.scenes_drawn = 0
        self.rig_params: RigParameters | None = None
        self.server: Any = None
        self._host, self._port = host, port
        on_diagnostics = partial(self._on_diagnostics,
                                 channel=self.channels[DIAGNOSTICS_TOPIC][0])
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diagnostics,
                                 DIAGNOSTICS_QOS, raw=True)
        # wall-clock timers on purpose: the view's work is paced by the wall clock (the
        # client's screen), not by the rig's (simulated) time
        self.create_timer(0.05, self._update_subscriptions, clock=WALL_CLOCK)
        poll_rate = DRAIN_RATE_HZ if self.drain else max_rate
        self._poll_timer = self.create_timer(1.0 / poll_rate, self._poll, clock=WALL_CLOCK)
        self._draw_timer = self.create_timer(1.0 / SCENE_RATE_HZ, self._draw, clock=WALL_CLOCK)
        for timer in (self._poll_timer, self._draw_timer):
            timer.cancel()  # until a client watches something

    def start(self) -> None:
        """Start the server; call once the node is in the executor that spins it (the
        parameter clients wait on that executor)."""
        self.rig_params = RigParameters(self, self.rig_namespace)
        self.server = foxglove.start_server(
            name=f'pendubot rig {rig_prefix(self.rig_namespace) or "/"}', host=self._host,
            port=self._port, capabilities=[Capability.Parameters, Capability.Time],
            server_listener=ViewListener(self), supported_encodings=['cdr'], context=self.fox)

    @property
    def port(self) -> int:
        """The port the server listens on (the one given, or the one chosen for 0)."""
        return self.server.port

    def _resolve(self, topic: str) -> str:
        if topic == CLOCK_TOPIC and self.rig_namespace.strip('/'):
            return f'{rig_prefix(self.rig_namespace)}/clock'  # the launcher's remap
        return self.resolve_topic_name(topic)

    def status(self, message: str, level: StatusLevel = StatusLevel.Info) -> None:
        """Send a status message to every client (and log it)."""
        if level == StatusLevel.Info:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        if self.server is not None:
            self.server.publish_status(message, level)

    def stop(self) -> None:
        if self.server is not None:
            self.server.stop()

    def destroy_node(self) -> None:
        self.reader.destroy_node()
        super().destroy_node()

    # ----------------------------------------------------------- subscriptions
    def client_subscribed(self, topic: str, change: int) -> None:
        """A client subscribed (+1) to or unsubscribed (-1) from the channel ``topic``."""
        with self._lock:
            self._client_subs[topic] = max(0, self._client_subs[topic] + change)

    def _watched(self) -> set[str]:
        with self._lock:
            return {t for t, n in self._client_subs.items() if n > 0}

    def wanted(self) -> set[str]:
        """The ROS topics (fully qualified) the clients' subscriptions need now."""
        watched = self._watched()
        gated = {self._resolve(t) for t in GATED_TOPICS}
        wanted = set()
        for channel in watched & set(self.channels) - {self._resolve(DIAGNOSTICS_TOPIC)}:
            source = self._source.get(channel, channel)
            if source != channel or self.loop_running or channel not in gated:
                wanted.add(source)
        if self.scene_topic in watched or self.tf_topic in watched:
            wanted |= self._scene_feeds
        if watched and not wanted & self._stamped:
            wanted.add(self._resolve(CLOCK_TOPIC))  # the time capability follows it
        return wanted

    def _update_subscriptions(self) -> None:
        wanted = self.wanted()
        for name in set(self._ros_subs) - wanted:
            self.reader.destroy_subscription(self._ros_subs.pop(name))
        for name in wanted - set(self._ros_subs):
            feed = name in self._feeds
            msg_type = self.channels[self._channel(name)][2]
            self._ros_subs[name] = self.reader.create_subscription(
                msg_type, name, never_called,
                DRAIN_QOS if self.drain and not feed else POLL_QOS, raw=True)
        watched = self._watched()
        clock = self._resolve(CLOCK_TOPIC)
        forwarded = {name for name in wanted if name == clock or (
            self._channel(name) in watched
            and self._source.get(self._channel(name), self._channel(name)) == name)}
        self._forwarded = sorted(forwarded,  # the sample times first
                                 key=lambda name: (name != clock, name not in self._stamped))
        self._scene_only = sorted(wanted - forwarded)
        # a view nobody watches wakes up only to look at the clients' subscriptions; one
        # that draws the scene only, only to draw it
        _run_timer(self._poll_timer, bool(self._forwarded))
        _run_timer(self._draw_timer, bool(wanted))

    def _channel(self, name: str) -> str:
        """The channel the ROS topic ``name`` is served on (a feed: its rig topic's)."""
        return self._feeds.get(name, name)

    def _take(self, name: str) -> list[bytes]:
        """The samples of ``name`` DDS holds now (the newest, or all when draining), oldest
        first; none if it is not subscribed (any more)."""
        sub = self._ros_subs.get(name)
        return [] if sub is None else take_serialized(sub, None if self.drain else 1)

    def _poll(self) -> None:
        """Forward what the forwarded topics' readers hold (``/clock`` first), with its log
        time: the sample's stamp, else the newest sample time seen."""
        for name in self._forwarded:
            channel, topic, _ = self.channels[self._channel(name)]
            for data in self._take(name):
                log_time = self._note_time(topic, data)
                if name in self._feeds:
                    self.newest[topic] = data
                channel.log(data, log_time=log_time)

    def _note_time(self, topic: str, data: bytes) -> int:
        """[ns] the log time of a sample of ``topic``; a ``/clock`` sample or a stamp moves
        the view's sim time on."""
        if topic == CLOCK_TOPIC:
            self.sim_time_ns = header_stamp_ns(data)
        elif topic in STAMPED_TOPICS:
            stamp = header_stamp_ns(data)
            self.sim_time_ns = max(self.sim_time_ns, stamp)
            return stamp
        return self.sim_time_ns

    def _on_diagnostics(self, data: bytes, channel: Channel) -> None:
        channel.log(data, log_time=self.sim_time_ns)
        if self.loop_running:
            return
        for status in deserialize_message(data, DiagnosticArray).status:
            if status_node(status, self.rig_namespace) != SIM_NODE:
                continue
            step = next((kv.value for kv in status.values if kv.key == 'step'), '0')
            # step 0 published is not enough: until it is answered the observer and the
            # controller may still hold their answers for the first reader to appear
            if step.isdigit() and int(step) > 0:
                self.loop_running = True

    # ------------------------------------------------------------------ scene
    def _on_description(self, data: bytes) -> None:
        self.urdf = data
        self._send_description()

    def _send_description(self) -> None:
        """Send the URDF to the clients that watch it (again: one may have come since)."""
        if self.urdf is not None and self.description.topic() in self._watched():
            self.description.log(self.urdf, log_time=self.sim_time_ns)

    def _draw(self) -> None:
        """Draw the arm (true state and estimate) and broadcast the newest sample time."""
        for name in self._scene_only:
            topic = self.channels[self._channel(name)][1]
            for data in self._take(name):
                self._note_time(topic, data)
                self.newest[topic] = data
        if self.sim_time_ns and self.server is not None:
            self.server.broadcast_time(self.sim_time_ns)
        entities = []
        for topic, label, y, color in ((TRUE_STATE_TOPIC, 'true state', 0.0, TRUE_COLOR),
                                       (JOINT_STATES_TOPIC, 'estimate', ESTIMATE_OFFSET,
                                        ESTIMATE_COLOR)):
            newest = self.newest.get(topic)
            if newest is None:
                continue
            try:
                stamp_ns, x = decode_joint_states(newest, topic)
            except MessageError:
                continue
            entities.append(arm_entity(topic, label, stamp_ns, x[0], x[2], y, color))
            if topic == JOINT_STATES_TOPIC:  # the URDF's arm, as the estimate has it
                self.tf.log(arm_transforms(stamp_ns, x[0], x[2]), log_time=self.sim_time_ns)
        if entities:
            self.scene.log(SceneUpdate(entities=entities), log_time=self.sim_time_ns)
            self.scenes_drawn += 1


def _run_timer(timer: Any, run: bool) -> None:
    """Start (reset) a cancelled ``timer``, or cancel a running one, as ``run`` says."""
    if run and timer.is_canceled():
        timer.reset()
    elif not run and not timer.is_canceled():
        timer.cancel()

