"""Small pieces every lab node uses: running it, counting bad input, diagnostics, publishing."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
import os
import signal
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .names import DIAGNOSTIC_TASKS, DIAGNOSTICS_TOPIC
from .qos import DIAGNOSTICS_QOS, LOOP_QOS
from .validation import MessageError

#: Steady clock for timers that wait on discovery (a wall-clock process) even when the
#: node runs on simulated time, which stands still while the loop is not closed.
WALL_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)

#: A sample stamp more than this far ahead of a node's own clock [ns] belongs to no sample
#: taken yet: a well-formed message from elsewhere, which would otherwise make the node drop
#: the real samples after it as going backwards.
MAX_STAMP_LEAD_NS = 1_000_000_000


def check_not_ahead(node: Node, stamp_ns: int, what: str) -> int:
    """Raise MessageError if stamp_ns is more than MAX_STAMP_LEAD_NS ahead of node's clock.

    Returns the node's clock reading [ns] it compared with (the message's arrival time).
    """
    now_ns = node.get_clock().now().nanoseconds
    lead = stamp_ns - now_ns
    if lead > MAX_STAMP_LEAD_NS:
        raise MessageError(f'{what} stamp {stamp_ns} ns is {lead * 1e-9:.3f} s ahead of this '
                           "node's clock")
    return now_ns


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


#: Counters whose rise within a diagnostics period makes the status WARN (besides every
#: ``dropped_<topic>``): the machine could not keep the rate, a watchdog applied 0 V, the
#: observer restarted at the measurement.
WARN_COUNTERS = ('late_samples', 'watchdog_events', 'restarts')
#: Counters whose rise makes it ERROR: the arm fell.
ERROR_COUNTERS = ('falls',)


def rig_hardware_id(namespace: str) -> str:
    """``hardware_id`` of the rig in ``namespace``: ``'pendubot:/'``, ``'pendubot:/rig2'``."""
    return 'pendubot:/' + namespace.strip('/')


def status_name(node_name: str, task: str) -> str:
    """A status name as diagnostic_updater forms it: ``'<node name>: <task>'``."""
    return f'{node_name}: {task}'


def assess(previous: Mapping[str, Any], values: Mapping[str, Any],
           errors: Mapping[str, bool] | None = None) -> tuple[bytes, list[str]]:
    """Level and reasons of a diagnostics report from its counters.

    ERROR if a condition in ``errors`` holds (name -> holds) or an `ERROR_COUNTERS` counter
    rose since ``previous`` (the last report's values); else WARN if a `WARN_COUNTERS` or
    ``dropped_*`` counter rose; else OK. reasons: the conditions that hold, then each
    counter that rose as ``'<name> +<rise>'``.
    """
    reasons = [name for name, holds in (errors or {}).items() if holds]
    level = DiagnosticStatus.ERROR if reasons else DiagnosticStatus.OK
    for key, value in values.items():
        watched = key in WARN_COUNTERS or key in ERROR_COUNTERS or key.startswith('dropped_')
        if not watched or isinstance(value, bool) or not isinstance(value, int):
            continue
        rise = value - int(previous.get(key, 0))
        if rise <= 0:
            continue
        reasons.append(f'{key} +{rise}')
        if key in ERROR_COUNTERS:
            level = DiagnosticStatus.ERROR
        elif level != DiagnosticStatus.ERROR:
            level = DiagnosticStatus.WARN
    return level, reasons


def diagnostic_value(text: str) -> object:
    """A /diagnostics value as the int, float or bool it spells, else the text itself."""
    if text in ('True', 'False'):
        return text == 'True'
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def status_values(status: DiagnosticStatus, typed: bool = False) -> dict[str, object]:
    """key -> value of a status's values: the strings, or with ``typed`` each as
    `diagnostic_value` reads it."""
    if typed:
        return {kv.key: diagnostic_value(kv.value) for kv in status.values}
    return {kv.key: kv.value for kv in status.values}


def status_node(status: DiagnosticStatus, namespace: str = '') -> str | None:
    """The lab node (e.g. ``'pendubot_sim'``) a /diagnostics status of the rig in
    ``namespace`` comes from; None for a status of anything else."""
    if status.hardware_id != rig_hardware_id(namespace):
        return None
    node = status.name.split(': ', 1)[0]
    task = DIAGNOSTIC_TASKS.get(node)
    return node if task is not None and status.name == status_name(node, task) else None


class Diagnostics:
    """Publishes one DiagnosticStatus of this node on /diagnostics when `publish` is called.

    Its name is ``'<node name>: <task>'`` as diagnostic_updater names a task's status, its
    ``hardware_id`` `rig_hardware_id` of the node's namespace. The level comes from `assess`
    over the period since the previous report, and the message says why when it is not OK.
    ``last`` is the status published last.
    """

    def __init__(self, node: Node, task: str | None = None) -> None:
        """task: default the lab node's `DIAGNOSTIC_TASKS` entry (``'status'`` for others)."""
        self._node = node
        self.name = status_name(node.get_name(),
                                task or DIAGNOSTIC_TASKS.get(node.get_name(), 'status'))
        self.hardware_id = rig_hardware_id(node.get_namespace())
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._previous: dict[str, Any] = {}
        self.last: DiagnosticStatus | None = None

    def publish(self, message: str, values: Mapping[str, Any],
                errors: Mapping[str, bool] | None = None) -> None:
        """message: the node's state; errors: conditions that make it ERROR (name -> holds)."""
        level, reasons = assess(self._previous, values, errors)
        self._previous = dict(values)
        status = DiagnosticStatus(
            level=level, name=self.name, hardware_id=self.hardware_id,
            message=f"{message}: {', '.join(reasons)}" if reasons else message,
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(array)
        self.last = status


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


def loop_answer_publisher(node: Node, msg_type: type, topic: str) -> HeldPublisher:
    """The publisher of a node's answer in the loop (``LOOP_QOS``).

    With ``use_sim_time`` (lockstep) it holds an answer that finds no subscriber and sends it
    from a `WALL_CLOCK` timer once one is matched; in real time it publishes directly.
    """
    lockstep = bool(node.get_parameter('use_sim_time').value)
    answer = HeldPublisher(node.create_publisher(msg_type, topic, LOOP_QOS), hold=lockstep)
    if lockstep:
        node.create_timer(0.02, answer.flush, clock=WALL_CLOCK)
    return answer


#: Environment variable that selects the executor of `spin_node`, one of `EXECUTORS`.
EXECUTOR_ENV = 'PENDUBOT_EXECUTOR'
#: ``events``: rclpy's experimental EventsExecutor, the default (the lockstep graph runs
#: 2.5-3x as fast, a real-time node needs 30-60 % of the CPU; see the README's performance
#: section); ``single``: the SingleThreadedExecutor that ``rclpy.spin`` uses.
EXECUTORS = ('events', 'single')
#: [s] `spin_until_stopped` spins in slices of this length: a signal stops a node within it.
SPIN_SLICE = 0.1


def make_executor(name: str | None = None, context: Context | None = None) -> Executor:
    """The executor ``name`` (on ``context``, default rclpy's); by default the one
    ``$PENDUBOT_EXECUTOR`` names, else ``events``."""
    name = name or os.environ.get(EXECUTOR_ENV) or EXECUTORS[0]
    if name == 'events':
        return EventsExecutor(context=context)
    if name == 'single':
        return SingleThreadedExecutor(context=context)
    raise ValueError(f'{EXECUTOR_ENV} must be one of {", ".join(EXECUTORS)}, got {name!r}')


class SignalStop(threading.Event):
    """An Event that SIGINT and SIGTERM set, for a loop that polls it and ends cleanly.

    Installs the handlers when made. ``why`` says what asked to stop: the signal's name or
    the reason given to `request`; None while running. rclpy's own handlers are not wanted
    with it (``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``): they would
    shut the context down from another thread while a callback may still be using it.
    """

    def __init__(self) -> None:
        super().__init__()
        self.why: str | None = None
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.request(signal.Signals(signum).name)

    def request(self, why: str) -> None:
        """Ask the loop to stop, for the reason ``why`` (the first reason given stays)."""
        if self.why is None:
            self.why = why
        self.set()


def spin_until_stopped(executor: Executor, stop: threading.Event) -> None:
    """Spin ``executor`` in slices of `SPIN_SLICE` s until ``stop`` is set or ROS shuts down.

    Slices, because the EventsExecutor of the rclpy 7.1.6 wheels busy-loops without
    dispatching anything when spun without a timeout, and because a signal handler of this
    process runs only between them (or within a callback).
    """
    if isinstance(executor, SingleThreadedExecutor):
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_SLICE)
        return
    while not stop.is_set() and rclpy.ok():
        executor.spin_until_future_complete(Future(), timeout_sec=SPIN_SLICE)


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> None:
    """A node's main: init, spin until SIGINT or SIGTERM, then destroy and shut down.

    The executor is `make_executor`'s. A signal only asks the spin loop to stop: rclpy's own
    handlers would shut the context down from another thread while a callback may still be
    publishing on it (the node then dies with an error, at about every second stop with the
    EventsExecutor), so they are not used.
    """
    stop = SignalStop()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        spin_until_stopped(executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
