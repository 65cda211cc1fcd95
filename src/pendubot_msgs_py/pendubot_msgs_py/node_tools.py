"""What every lab node uses at run time: executors, signal handling, held lockstep answers,
the stamp check against the node's clock (its diagnostics are `diagnostics`)."""

from __future__ import annotations

from collections.abc import Callable
import gc
import os
import signal
import threading
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .qos import LOOP_WRITER_QOS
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
    """The publisher of a node's answer in the loop (``LOOP_WRITER_QOS``).

    With ``use_sim_time`` (lockstep) it holds an answer that finds no subscriber and sends it
    from a `WALL_CLOCK` timer once one is matched; in real time it publishes directly.
    """
    lockstep = bool(node.get_parameter('use_sim_time').value)
    answer = HeldPublisher(node.create_publisher(msg_type, topic, LOOP_WRITER_QOS), hold=lockstep)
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


def spin_slice(executor: Executor, timeout_sec: float) -> None:
    """Spin ``executor`` once for at most ``timeout_sec``: the SingleThreadedExecutor runs one
    callback, the EventsExecutor every event for the whole slice (see `spin_until_stopped`)."""
    if isinstance(executor, SingleThreadedExecutor):
        executor.spin_once(timeout_sec=timeout_sec)
    else:
        executor.spin_until_future_complete(Future(), timeout_sec=timeout_sec)


def spin_until_stopped(executor: Executor, stop: threading.Event) -> None:
    """Spin ``executor`` in slices of `SPIN_SLICE` s until ``stop`` is set or ROS shuts down.

    Slices, because the EventsExecutor of the rclpy 7.1.6 wheels busy-loops without
    dispatching anything when spun without a timeout, and because a signal handler of this
    process runs only between them (or within a callback).
    """
    while not stop.is_set() and rclpy.ok():
        spin_slice(executor, SPIN_SLICE)


def freeze_heap() -> None:
    """Move every object made so far (modules, the node, its entities) out of the garbage
    collector's reach (`gc.freeze`): a full collection then walks only what the loop
    allocates, not the whole interpreter, and no longer holds a real-time node for
    milliseconds. Call once after set-up."""
    gc.collect()
    gc.freeze()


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
        freeze_heap()
        spin_until_stopped(executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
