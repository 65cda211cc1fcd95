"""The graph harness: the real graph up in separate processes, watched from the test process
by a probe node (`GraphRun`), and the balance checks on what the probe recorded.

The probe reads over UDP alone, as the recorder does (`pendubot_lab.rig.dds_transport`):
on a busy machine the test process is the one starved of CPU (the nodes may run at a raised
priority), and a shared-memory reader that does not answer a writer's health check in time
(1 s) gets its port marked broken by that writer and may never hear from it again (a probe
that got no ``true_state`` from the sim at all). `load_udp_profile` must run before any
rclpy context of the session (conftest.py calls it), `on_udp_alone` is the environment of
the probe's context while it is made; the nodes, started with the environment outside it,
stay on shared memory.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import os

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from rcl_interfaces.msg import Parameter as RclParameter
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState

from pendubot_lab.rig.dds_transport import udp_transport_env
from pendubot_lab.rig.launcher import NODES, GraphOptions, GraphProcesses
from pendubot_model.model import upright_error as model_upright_error
from pendubot_msgs_py.controller_state import parse_controller_state
from pendubot_msgs_py.names import CONTROLLER_STATE_TOPIC, SIM_NODE, TRUE_STATE_TOPIC
from pendubot_msgs_py.qos import RECORD_QOS
from pendubot_msgs_py.wire import decode_joint_states


@contextmanager
def on_udp_alone() -> Iterator[None]:
    """While inside, an rclpy context made in this process (its init and its first node)
    takes part in the graph over UDP alone, on this machine only (the variables of
    ``dds_transport.udp_transport_env``, put back on leaving)."""
    changes = udp_transport_env(os.environ)
    saved = {name: os.environ.get(name) for name in changes}
    os.environ.update(changes)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def load_udp_profile() -> None:
    """Make Fast DDS load the UDP profile in this process: it reads its profile file once,
    for the process's first participant, so this must come before any other rclpy context
    of the session. The profile is then every participant's default; a context made outside
    `on_udp_alone` (with ``LOCALHOST``) still gets the shared memory rmw_fastrtps adds."""
    with on_udp_alone():
        context = Context()
        rclpy.init(context=context)
        try:
            Node('testkit_udp_profile', context=context).destroy_node()
        finally:
            rclpy.shutdown(context=context)


class GraphRun:
    """A running graph plus a probe node recording true_state and controller_state.

    In lockstep the sim waits for the probe's true_state subscription, so the recording
    starts at step 0; like the Recorder, the probe subscribes to true_state only once the
    controller's controller_state publisher is matched, so that topic too is complete from
    step 0 (discovery between two processes can take seconds). A lockstep graph sends two
    recorded messages per step, faster than a probe that parses each one can take them
    (it would lose samples, and its parameter calls would wait behind the backlog): the
    probe spins the EventsExecutor (in slices, see ``node_tools.spin_until_stopped``),
    keeps the serialized bytes (raw subscriptions) and decodes them when `states` or
    `controller` is read.

    The probe keeps one parameter client per node (`parameter_client`): a service client
    is ready as soon as the probe has matched the node's service, but the node answers it
    only once it has matched the client's reply reader in turn (rmw_fastrtps waits a short
    while for that, then drops the answer), so on a busy machine a call on a client made
    just before could go unanswered.
    """

    #: Name of the probe node.
    PROBE_NAME = 'graph_test_probe'

    def __init__(self, opts: GraphOptions, order: tuple[str, ...] = NODES,
                 start_delay: float = 0.0, record_controller: bool = True,
                 autostart: bool = True) -> None:
        """record_controller: record ``controller_state`` (else true_state is joined at
        once); autostart=False: start the graph later, with `start`."""
        if opts.clock == 'lockstep':
            sim = opts.node_params.setdefault(SIM_NODE, {})
            sim.setdefault('wait_for_true_state_subscribers', 1)
        self.graph = GraphProcesses(opts, order)
        self.start_delay = start_delay
        self.record_controller = record_controller
        self.autostart = autostart
        self._states: list[tuple[int, np.ndarray]] = []
        self._controller: list[dict] = []
        self._state_bytes: list[bytes] = []
        self._controller_bytes: list[bytes] = []
        self._parameter_clients: dict[str, AsyncParameterClient] = {}

    def __enter__(self) -> GraphRun:
        self.context = Context()
        with on_udp_alone():
            rclpy.init(context=self.context, domain_id=self.graph.opts.domain_id)
            self.node = Node(self.PROBE_NAME, context=self.context,
                             namespace=self.graph.opts.namespace or None)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._controller_sub = None
        if self.record_controller:
            self._controller_sub = self.node.create_subscription(
                DiagnosticStatus, CONTROLLER_STATE_TOPIC, self._controller_bytes.append,
                RECORD_QOS, raw=True)
        self._subscribe_more()
        self._staged = self.graph.opts.clock == 'lockstep' and self.record_controller
        if not self._staged:
            self._subscribe_true_state()
        if self.autostart:
            try:
                self.start()
            except BaseException:
                self.__exit__()
                raise
        return self

    def _subscribe_more(self) -> None:
        """Hook: further subscriptions of the probe, made before the graph starts."""

    def start(self) -> None:
        """Start the graph (done by __enter__ unless autostart=False)."""
        self.graph.start(self.start_delay)
        if self._staged:
            self.spin_until(lambda: self._controller_sub.get_publisher_count() > 0, 60,
                            'the controller_state publisher')
            self._subscribe_true_state()

    def _subscribe_true_state(self) -> None:
        self.node.create_subscription(JointState, TRUE_STATE_TOPIC, self._state_bytes.append,
                                      RECORD_QOS, raw=True)

    def __exit__(self, *exc: object) -> None:
        self.codes = self.graph.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    @property
    def states(self) -> list[tuple[int, np.ndarray]]:
        """The true_state samples so far: (stamp [ns], x (4,) [q1, q1dot, q2, q2dot])."""
        for data in self._state_bytes[len(self._states):]:
            stamp_ns, x = decode_joint_states(data, 'true_state')
            self._states.append((stamp_ns, np.array(x)))
        return self._states

    @property
    def controller(self) -> list[dict]:
        """The controller_state records so far (``parse_controller_state`` dicts)."""
        for data in self._controller_bytes[len(self._controller):]:
            self._controller.append(parse_controller_state(
                deserialize_message(data, DiagnosticStatus)))
        return self._controller

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the probe until done() or fail after timeout wall seconds (or a node died)."""
        self.graph.spin_until(self.executor, done, timeout, what)

    def _await(self, future: Future, what: str, timeout: float = 20.0) -> object:
        self.spin_until(future.done, timeout, what)
        return future.result()

    def parameter_client(self, node_name: str) -> AsyncParameterClient:
        """The probe's parameter client of a graph node (made once, when first asked for,
        and ready: its services matched)."""
        client = self._parameter_clients.get(node_name)
        if client is None:
            client = AsyncParameterClient(self.node, node_name)
            self._parameter_clients[node_name] = client
        self.spin_until(client.services_are_ready, 30, f'the parameter services of {node_name}')
        return client

    def set_parameters(self, node_name: str, **values: object) -> list[SetParametersResult]:
        """Set parameters of a graph node through its set_parameters service."""
        client = self.parameter_client(node_name)
        params = [Parameter(name, value=value) for name, value in values.items()]
        return list(self._await(client.set_parameters(params), 'set_parameters').results)

    def set_parameters_atomically(self, node_name: str, **values: object
                                  ) -> SetParametersResult:
        """All or nothing, through the set_parameters_atomically service."""
        client = self.parameter_client(node_name)
        params = [Parameter(name, value=value) for name, value in values.items()]
        return self._await(client.set_parameters_atomically(params),
                           'set_parameters_atomically').result

    def get_parameters(self, node_name: str, *names: str) -> dict[str, object]:
        client = self.parameter_client(node_name)
        reply = self._await(client.get_parameters(list(names)), 'get_parameters')
        return {n: Parameter.from_parameter_msg(RclParameter(name=n, value=v)).value
                for n, v in zip(names, reply.values, strict=True)}

    def sim_time(self) -> float:
        """Simulated seconds from the first recorded sample to the newest."""
        if not self.states:
            return 0.0
        return (self.states[-1][0] - self.states[0][0]) * 1e-9

    def run_for(self, seconds: float, timeout: float) -> None:
        self.spin_until(lambda: self.sim_time() >= seconds, timeout,
                        f'{seconds} s of simulated time')

    def phase(self) -> str | None:
        return self.controller[-1]['phase'] if self.controller else None

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(t: (N,) [s] from the first sample, x: (N, 4)) of the recorded true state."""
        stamps = np.array([s for s, _ in self.states], dtype=np.int64)
        return (stamps - stamps[0]) * 1e-9, np.array([x for _, x in self.states])


def upright_error(x: np.ndarray) -> float:
    """How far link 2 is from upright [rad], of a state x: (4,) [q1, q1dot, q2, q2dot]."""
    return model_upright_error(x[0], x[2])


def balanced_for(run: GraphRun, since_ns: int) -> float:
    """Seconds of uninterrupted balance up to the newest controller state, from since_ns."""
    newest = first = None
    for c in reversed(run.controller):
        if c['stamp_ns'] < since_ns or c['phase'] != 'balance':
            break
        newest = c['stamp_ns'] if newest is None else newest
        first = c['stamp_ns']
    return 0.0 if newest is None else (newest - first) * 1e-9


def wait_balanced(run: GraphRun, since_ns: int, seconds: float, timeout: float) -> None:
    """Wait for `seconds` of uninterrupted balance after since_ns.

    On a loaded machine a real-time arm now and then falls (a node held up for longer than
    command_timeout) and the supervisor catches it again; this waits for that too.
    """
    run.spin_until(lambda: balanced_for(run, since_ns) >= seconds, timeout,
                   f'{seconds} s of balance')
    # The balance is judged from controller_state; the sim's true_state reaches the probe on
    # its own match, which on a loaded machine may come seconds later (the sim builds it
    # only once it sees a subscriber): the callers read run.states next.
    run.spin_until(lambda: bool(run.states) and run.states[-1][0] >= since_ns, timeout,
                   'true_state samples at the probe')
