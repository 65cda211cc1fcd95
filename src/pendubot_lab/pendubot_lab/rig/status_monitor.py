"""The starter's watch on its rig: the status line, the lateness warning, the run's time.

`StatusMonitor` reads ``controller_state`` and ``true_state`` (and, for a controller of
one's own, ``motor_voltage``) through polled readers (`POLL_QOS`, on a node that no executor
spins): the starter takes the newest sample of each when it looks (`StatusMonitor.poll`, a
few times a second), so its own work does not grow with the loop's rate. Were a callback
to run per message, the starter of a lockstep rig would decode thousands of samples a
second on the cores the loop runs on (measured: half a core at 1600 steps/s). Only
``/diagnostics`` (about one report a second from each node: the sim's count for
`LateWatch`, the controller's say when it waits too long) has a callback, on the monitor
node itself. The status line ends with the controller's last report that was not OK (a
settle past its bound, swing-ups that keep missing, a fall), for as long as it lasts.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_msgs_py.controller_state import parse_controller_state
from pendubot_msgs_py.diagnostics import status_node, status_values
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    DIAGNOSTICS_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    SIM_NODE,
    TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.node_tools import never_called, take_serialized
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS, POLL_QOS
from pendubot_msgs_py.validation import MessageError
from pendubot_msgs_py.wire import decode_joint_states

#: Share of late samples in one sim report (1 s) above which the starter warns.
LATE_WARN_SHARE = 0.01
#: [s] the warning comes at most this often while the machine stays behind, each time with
#: the count of late samples since the one before.
LATE_WARN_INTERVAL = 60.0
#: [s] with a controller of one's own, the monitor lets the sim start only this long after
#: that controller's motor_voltage publisher has appeared: an answer it sends before its
#: publisher has matched the sim's subscription would be lost (the lab's nodes hold such an
#: answer, see node_tools.HeldPublisher; a node of one's own may not).
OWN_CONTROLLER_SETTLE = 1.0


class LateWatch:
    """Watches the sim's ``late_samples`` and ``step`` counters (its /diagnostics, each
    second) and says when more than `LATE_WARN_SHARE` of a report's samples came late: at
    once the first time, then at most every `LATE_WARN_INTERVAL` seconds, each warning one
    line with the count of late samples since the warning before (since the first report
    for the first), never a line per late sample."""

    def __init__(self, rate: float, interval: float = LATE_WARN_INTERVAL) -> None:
        """rate: the rig's sample rate [Hz]; interval: [s] between two warnings at least."""
        self.rate = rate
        self.interval = interval
        self._last: tuple[int, int] | None = None
        self._counted_from: tuple[int, int] | None = None  # (step, late) the count starts at
        self._behind = False  # a report above the share since the last warning
        self._warned_at: float | None = None

    def update(self, values: Mapping[str, object], now: float | None = None) -> str | None:
        """The warning to print for this sim report (its /diagnostics values, text), if
        any. now: monotonic time [s] (default: the clock's)."""
        try:
            step, late = int(str(values['step'])), int(str(values['late_samples']))
        except (KeyError, ValueError):
            return None
        last, self._last = self._last, (step, late)
        if self._counted_from is None:
            self._counted_from = (step, late)
        if last is None or step - last[0] < 10:
            return None
        if (late - last[1]) / (step - last[0]) > LATE_WARN_SHARE:
            self._behind = True
        now = time.monotonic() if now is None else now
        if not self._behind or (self._warned_at is not None
                                and now - self._warned_at < self.interval):
            return None
        first_step, first_late = self._counted_from
        samples, count = step - first_step, late - first_late
        self._counted_from, self._behind, self._warned_at = (step, late), False, now
        return (f'warning: {count} of the last {samples} samples came late '
                f'({100 * count / samples:.1f} %): this machine does not keep {self.rate:g} Hz '
                'in real time. Try --clock lockstep (as fast as the loop answers, on '
                'simulated time) or a lower --rate.')


class StatusMonitor(Node):
    """Keeps the newest controller state and true state for the status line.

    Call `poll` to take the newest samples. With ``staged``, it subscribes to ``true_state``
    only once the controller's ``controller_state`` publisher is matched (`poll` checks): a
    lockstep sim that waits for this ``true_state`` subscriber then starts with both topics
    seen from step 0. With ``own_controller`` (a controller of one's own, which may publish
    no ``controller_state``) it also takes the voltage from ``motor_voltage``, and staged it
    waits for that topic's publisher instead, and `OWN_CONTROLLER_SETTLE` more.
    """

    def __init__(self, staged: bool = False, namespace: str = '',
                 late_watch: LateWatch | None = None, own_controller: bool = False,
                 context: Context | None = None) -> None:
        """context: the rclpy context to join (default: rclpy's)."""
        super().__init__('pendubot_status_monitor', context=context)
        self.namespace = namespace
        self.late_watch = late_watch
        self.warnings: list[str] = []
        #: the controller's last /diagnostics message if its level was not OK, else ''
        self.controller_report = ''
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                 DIAGNOSTICS_QOS)
        self.state: dict | None = None
        self.voltage = math.nan
        self.x: tuple[float, ...] | None = None
        self.first_stamp_ns: int | None = None
        self.stamp_ns = 0
        #: the polled readers' node: never spun (module docstring)
        self.reader = Node('pendubot_status_monitor_reader', context=self.context)
        self._state_sub = self._poll_reader(DiagnosticStatus, CONTROLLER_STATE_TOPIC)
        self._voltage_sub = None
        self._join_sub = self._state_sub
        self._join_delay = 0.0
        if own_controller:
            self._voltage_sub = self._poll_reader(Float64, MOTOR_VOLTAGE_TOPIC)
            self._join_sub = self._voltage_sub
            self._join_delay = OWN_CONTROLLER_SETTLE
        self._joinable_since: float | None = None
        self._true_state_sub: Subscription | None = None
        if not staged:
            self._join_delay = 0.0
            self.join()

    def _poll_reader(self, msg_type: type, topic: str) -> Subscription:
        return self.reader.create_subscription(msg_type, topic, never_called, POLL_QOS,
                                               raw=True)

    def join(self) -> None:
        """Subscribe to true_state, once controller_state (with a controller of one's own:
        motor_voltage) is matched (no-op after that)."""
        if self._true_state_sub is not None:
            return
        if self._joinable_since is None and self._join_sub.get_publisher_count() > 0:
            self._joinable_since = time.monotonic()
        if (self._joinable_since is not None
                and time.monotonic() - self._joinable_since >= self._join_delay):
            self._true_state_sub = self._poll_reader(JointState, TRUE_STATE_TOPIC)

    def poll(self) -> None:
        """Take the newest sample of each topic (a malformed one is skipped); `join`."""
        self.join()
        for data in take_serialized(self._state_sub):
            try:
                self.state = parse_controller_state(deserialize_message(data, DiagnosticStatus))
            except (MessageError, ValueError):
                pass
        if self._voltage_sub is not None:
            for data in take_serialized(self._voltage_sub):
                self.voltage = deserialize_message(data, Float64).data
        if self._true_state_sub is not None:
            for data in take_serialized(self._true_state_sub):
                try:
                    stamp_ns, x = decode_joint_states(data, 'true_state')
                except MessageError:
                    continue
                if self.first_stamp_ns is None:
                    self.first_stamp_ns = stamp_ns
                self.stamp_ns = stamp_ns
                self.x = x

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status_node(status, self.namespace)
            if node == SIM_NODE and self.late_watch is not None:
                warning = self.late_watch.update(status_values(status))
                if warning:
                    self.warnings.append(warning)
            elif node == CONTROLLER_NODE:
                self.controller_report = (status.message if status.level != DiagnosticStatus.OK
                                          else '')

    def elapsed(self) -> float:
        """Simulated seconds since the first sample seen."""
        return 0.0 if self.first_stamp_ns is None else (self.stamp_ns - self.first_stamp_ns) * 1e-9

    def status_line(self) -> str:
        if self.x is None:
            return 'waiting for the graph...'
        s = self.state or {}
        sigma = s.get('sigma', math.nan)
        line = (f"t={self.elapsed():7.2f} s  phase={s.get('phase') or '?':9s} "
                f"mode={s.get('mode') or '?':11s} q1={math.degrees(self.x[0]):7.2f} deg  "
                f'q2={math.degrees(self.x[2]):7.2f} deg  '
                f"V={s.get('voltage', self.voltage):6.3f} V  sigma={sigma:7.4f}")
        return f'{line}  ! {self.controller_report}' if self.controller_report else line

    def destroy_node(self) -> None:
        self.reader.destroy_node()
        super().destroy_node()
