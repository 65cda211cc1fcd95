"""The lab's ``/diagnostics``: status names, hardware id, levels, and reading statuses back.

Every node reports one status a second, named ``<node>: <task>`` as diagnostic_updater
forms them, with ``hardware_id`` ``pendubot:<namespace>``; the level is WARN when a counter
rose in the last period and ERROR for a fall or stale estimates (`assess`). `status_node`
and `status_values` read a status back (the starter, the tools and the tests use them).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from .names import DIAGNOSTIC_TASKS, DIAGNOSTICS_TOPIC
from .qos import DIAGNOSTICS_QOS
from .quick_log import QuickLog
from .wire import encode_diagnostics


class RejectCounter:
    """Counts dropped messages per topic and warns about them, throttled (every 2 s; on the
    sample path, so through `QuickLog`)."""

    def __init__(self, node: Node) -> None:
        self._log = QuickLog(node.get_logger())
        self.counts: Counter[str] = Counter()

    def reject(self, topic: str, reason: str) -> None:
        self.counts[topic] += 1
        self._log.warning(
            f'dropped a message on {topic}: {reason} ({self.counts[topic]} dropped so far)',
            throttle_s=2.0)

    def as_values(self) -> dict[str, int]:
        return {f'dropped_{topic}': n for topic, n in sorted(self.counts.items())}


#: Counters whose rise within a diagnostics period makes the status WARN (besides every
#: ``dropped_<topic>``): the machine could not keep the rate, a watchdog applied 0 V, the
#: observer restarted at the measurement, a live change was not made (its law did not
#: build for the new values).
WARN_COUNTERS = ('late_samples', 'watchdog_events', 'restarts', 'recorders_dropped',
                 'changes_not_made')
#: Counters whose rise makes it ERROR: the arm fell, the balance law failed (raised or gave
#: no finite voltage).
ERROR_COUNTERS = ('falls', 'law_faults')


def rig_hardware_id(namespace: str) -> str:
    """``hardware_id`` of the rig in ``namespace``: ``'pendubot:/'``, ``'pendubot:/rig2'``."""
    return 'pendubot:/' + namespace.strip('/')


def status_name(node_name: str, task: str) -> str:
    """A status name as diagnostic_updater forms it: ``'<node name>: <task>'``."""
    return f'{node_name}: {task}'


def assess(previous: Mapping[str, Any], values: Mapping[str, Any],
           errors: Mapping[str, bool] | None = None,
           warnings: Mapping[str, bool] | None = None) -> tuple[bytes, list[str]]:
    """Level and reasons of a diagnostics report from its counters.

    ERROR if a condition in ``errors`` holds (name -> holds) or an `ERROR_COUNTERS` counter
    rose since ``previous`` (the last report's values); else WARN if a condition in
    ``warnings`` holds or a `WARN_COUNTERS`, ``dropped_*`` or ``lost_*`` counter rose; else
    OK. reasons: the conditions that hold (errors first), then each counter that rose as
    ``'<name> +<rise>'``.
    """
    reasons = [name for name, holds in (errors or {}).items() if holds]
    level = DiagnosticStatus.ERROR if reasons else DiagnosticStatus.OK
    warned = [name for name, holds in (warnings or {}).items() if holds]
    if warned and level != DiagnosticStatus.ERROR:
        level = DiagnosticStatus.WARN
    reasons += warned
    for key, value in values.items():
        watched = (key in WARN_COUNTERS or key in ERROR_COUNTERS
                   or key.startswith(('dropped_', 'lost_')))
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
    The message goes as serialized bytes (`wire.encode_diagnostics`): building the
    ``DiagnosticArray`` object took a real-time node's callback up to a few milliseconds once
    a second. ``last`` is the status published last (built when asked for).
    """

    def __init__(self, node: Node, task: str | None = None) -> None:
        """task: default the lab node's `DIAGNOSTIC_TASKS` entry (``'status'`` for others)."""
        self._node = node
        self.name = status_name(node.get_name(),
                                task or DIAGNOSTIC_TASKS.get(node.get_name(), 'status'))
        self.hardware_id = rig_hardware_id(node.get_namespace())
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._previous: dict[str, Any] = {}
        self._last: tuple[bytes, str, list[tuple[str, str]]] | None = None

    @property
    def last(self) -> DiagnosticStatus | None:
        """The status published last (None before the first)."""
        if self._last is None:
            return None
        level, message, items = self._last
        return DiagnosticStatus(level=level, name=self.name, hardware_id=self.hardware_id,
                                message=message,
                                values=[KeyValue(key=k, value=v) for k, v in items])

    def publish(self, message: str, values: Mapping[str, Any],
                errors: Mapping[str, bool] | None = None,
                warnings: Mapping[str, bool] | None = None) -> None:
        """message: the node's state; errors, warnings: conditions that make it ERROR, WARN
        (name -> holds)."""
        level, reasons = assess(self._previous, values, errors, warnings)
        self._previous = dict(values)
        text = f"{message}: {', '.join(reasons)}" if reasons else message
        items = [(str(k), str(v)) for k, v in values.items()]
        stamp_ns = self._node.get_clock().now().nanoseconds
        self._pub.publish(encode_diagnostics(stamp_ns, level, self.name, text,
                                             self.hardware_id, items))
        self._last = (level, text, items)
