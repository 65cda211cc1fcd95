"""What every lab node uses at run time: executors, signal handling, held lockstep answers,
the stamp check against the node's clock (its diagnostics are `diagnostics`), and the watch
that ends a process started by a starter when the starter is gone."""

from __future__ import annotations

from collections.abc import Callable
import gc
import os
import signal
import sys
import threading
import time
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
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


# ----------------------------------------------------------------------------- polled readers
def never_called(data: bytes) -> None:
    """The callback of a polled reader: a raw subscription on a node that no executor spins,
    whose messages its owner takes with `take_serialized`."""


def take_serialized(sub: Subscription, limit: int | None = 1) -> list[bytes]:
    """The messages DDS holds for ``sub`` (raw), oldest first, at most ``limit`` (None: all).

    With `POLL_QOS` (keep-last 1) that is the newest sample, or none if nothing came since
    the last take.
    """
    taken: list[bytes] = []
    with sub.handle:
        take, msg_type = sub.handle.take_message, sub.msg_type
        while (limit is None or len(taken) < limit) and (got := take(msg_type, True)):
            taken.append(got[0])  # (serialised message, message info)
    return taken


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

    The Event's lock is re-entrant: a signal may come while the handler of the one before
    is inside `set` (a starter that dies sends its children the parent-death signal once for
    each of its threads), and with the plain lock of ``threading.Event`` the handler then
    waits for itself for ever.
    """

    def __init__(self) -> None:
        super().__init__()
        self._cond = threading.Condition(threading.RLock())
        self.why: str | None = None
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        if not self.is_set():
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


#: Environment variable with the pid of the process that started this one and that it must
#: not outlive (a starter sets it, see ``pendubot_lab.rig.launcher.start_child``).
PARENT_PID_ENV = 'PENDUBOT_PARENT_PID'
#: [s] `watch_parent` looks at the parent this often.
PARENT_CHECK_INTERVAL = 0.1
#: [s] a process whose parent has gone and that is still running this long after it was asked
#: to stop is killed (`watch_parent`).
ORPHAN_EXIT_GRACE = 1.0
#: Exit status of a process that `watch_parent` ended itself (when SIGALRM did not end it).
ORPHAN_EXIT_STATUS = 3
#: The kernel's flag of a process that is ending (linux/sched.h ``PF_EXITING``).
PF_EXITING = 0x4


def process_start_ticks(pid: int) -> int | None:
    """When process ``pid`` started [clock ticks after boot]; None if it is gone, ending or a
    zombie.

    With the pid, it names one process: a pid used again later has another start time. A
    process whose main thread has ended is a zombie for this (Linux shows its leader so
    while its other threads are still being torn down).
    """
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rpartition(')')[2].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    # After the command: state (field 3), flags (field 9), ... starttime (field 22).
    if fields[0] in ('Z', 'X') or int(fields[6]) & PF_EXITING:
        return None
    return int(fields[19])


class ParentWatch:
    """Stops a process whose parent has ended, and kills it if it does not end by itself.

    The parent is gone once the process that was it has ended or is ending (`gone`). A
    daemon thread looks at the parent every `PARENT_CHECK_INTERVAL` s; once it is gone
    (or was gone already) it `arm`s a timer that kills this process (SIGALRM, whose default
    action ends it) ``grace`` s later, and requests the stop with the reason
    ``'parent gone'``. The main thread, once its loop has ended, calls `end_if_gone`: a
    process with nothing left to save (a node, the live view) ends there and then, without
    shutting ROS down or finalizing the interpreter, which on a busy 2-core machine took
    from 0.3 s to more than 2 s and serves nobody once the starter is gone. A process with
    files to close (the recorder) calls `before_shutdown` instead, which arms the timer
    even if the watch thread has not run yet (it needs the GIL), closes them, and calls
    `end_if_gone` last. A process with a SIGALRM handler of its own ends with `os._exit`
    (status `ORPHAN_EXIT_STATUS`) a second after the timer. The parent need not be the
    direct one (e.g. a starter that ran this through ``nice``).
    """

    def __init__(self, stop: SignalStop, parent: int, grace: float = ORPHAN_EXIT_GRACE) -> None:
        self.stop = stop
        self.parent = parent
        self.grace = grace
        self._started = process_start_ticks(parent)
        self._armed = threading.Lock()
        self._thread = threading.Thread(target=self._watch, name='parent-watch', daemon=True)
        self._thread.start()

    def gone(self) -> bool:
        """Whether the parent has ended or is ending.

        Judged by the parent process itself, not by ``getppid``: the parent-death signal
        comes when the thread that started this process ends, and while the parent's other
        threads are still being torn down this process is handed to one of them, so
        ``getppid`` still names the parent that is dying. Only a parent whose start time was
        not known (gone already, or not readable) is judged by ``getppid``.
        """
        if self._started is not None:
            return process_start_ticks(self.parent) != self._started
        return os.getppid() != self.parent

    def arm(self) -> None:
        """Kill this process (SIGALRM) ``grace`` s from now, unless armed already."""
        if self._armed.acquire(blocking=False):
            signal.setitimer(signal.ITIMER_REAL, self.grace)

    def before_shutdown(self) -> None:
        """Arm the timer now if the parent is gone (call from the main thread)."""
        if self.gone():
            self.arm()

    def end_if_gone(self, status: int = 0) -> None:
        """End this process now, with ``status``, if the parent is gone (call from the main
        thread)."""
        if self.gone():
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(status)

    def _watch(self) -> None:
        while not self.gone():
            time.sleep(PARENT_CHECK_INTERVAL)
        self.arm()  # first: nothing may keep the timer from being armed
        self.stop.request('parent gone')
        time.sleep(self.grace + 1.0)
        os._exit(ORPHAN_EXIT_STATUS)


def watch_parent(stop: SignalStop, grace: float = ORPHAN_EXIT_GRACE,
                 parent: int | None = None) -> ParentWatch | None:
    """A `ParentWatch` of ``parent`` (default: the pid in `PARENT_PID_ENV`) that stops
    ``stop``; None (no watch) when no parent is named."""
    if parent is None:
        try:
            parent = int(os.environ[PARENT_PID_ENV])
        except (KeyError, ValueError):
            return None
    return ParentWatch(stop, parent, grace)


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


class StopFlag:
    """Whether the node's process has been asked to stop: a node that has one as its
    ``stopping`` attribute gets `spin_node`'s stop event (a service can then refuse what
    the node will not do any more, in the last slice it spins)."""

    def __init__(self) -> None:
        self.event: threading.Event | None = None

    def __call__(self) -> bool:
        return self.event is not None and self.event.is_set()


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> None:
    """A node's main: init, spin until SIGINT or SIGTERM, then destroy and shut down.

    The executor is `make_executor`'s. A signal only asks the spin loop to stop: rclpy's own
    handlers would shut the context down from another thread while a callback may still be
    publishing on it (the node then dies with an error, at about every second stop with the
    EventsExecutor), so they are not used. A node started by a starter ends when the starter
    does (`watch_parent`). A start-up parameter the node refuses (a value out of range, a
    balance law that does not load) ends it with one line naming the reason, exit status 2.
    """
    stop = SignalStop()
    watch = watch_parent(stop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    try:
        try:
            node = make_node()
        except (ValueError, InvalidParameterValueException) as err:
            print(f'[ERROR] {getattr(make_node, "__name__", "node")}: refused its start-up '
                  f'parameters: {err}', file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        flag = getattr(node, 'stopping', None)
        if isinstance(flag, StopFlag):
            flag.event = stop
        executor = make_executor()
        executor.add_node(node)
        freeze_heap()
        spin_until_stopped(executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        steps: list[Callable[[], object]] = [executor.shutdown] if executor is not None else []
        steps += [node.destroy_node] if node is not None else []
        for step in [*steps, rclpy.try_shutdown]:
            if watch is not None:
                watch.end_if_gone()  # an orphan: nobody is left to shut down for
            step()
