"""Where a late real-time sample lost its time: in the sim, the observer or the controller.

From a recording of a real-time run (``scripts/record.py``, which keeps each message's
publish time, the publisher's source timestamp), for samples k and k+1 in stamp order:

    observer   = joint_states(k) published - encoders(k) published
    controller = motor_voltage(k) published - joint_states(k) published
    tick       = encoders(k+1) published - encoders(k) published

where motor_voltage(k) is the first command published after joint_states(k). The answer to
sample k is late when motor_voltage(k) is published after encoders(k+1), as the sim counts
a late sample. Its cause is the sim when the tick was shorter than half a period (the sim
itself was held up and is catching up), else whichever of the observer and the controller
took longer. All clocks are the machine's one wall clock.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pendubot_lab.recording.reading import read_messages
from pendubot_msgs_py.names import ENCODERS_TOPIC, JOINT_STATES_TOPIC, MOTOR_VOLTAGE_TOPIC
from pendubot_msgs_py.wire import header_stamp_ns

CAUSES = ('sim', 'observer', 'controller')


def publish_times(path: str | Path) -> tuple[dict[int, int], dict[int, int], np.ndarray]:
    """The loop topics' publish times [ns]: ``encoders`` and ``joint_states`` by stamp
    (stamp -> publish time), ``motor_voltage``'s sorted."""
    stamped: dict[str, dict[int, int]] = {ENCODERS_TOPIC: {}, JOINT_STATES_TOPIC: {}}
    commands = []
    for channel, _schema, msg in read_messages(path, on_truncated=lambda err: None):
        topic = channel.topic.rsplit('/', 1)[-1]
        if topic in stamped:
            stamped[topic].setdefault(header_stamp_ns(msg.data), msg.publish_time)
        elif topic == MOTOR_VOLTAGE_TOPIC:
            commands.append(msg.publish_time)
    return (stamped[ENCODERS_TOPIC], stamped[JOINT_STATES_TOPIC],
            np.sort(np.array(commands, dtype=np.int64)))


def step_delays(path: str | Path) -> np.ndarray:
    """(N, 4) [ns] per sample with its messages and the next sample's encoders recorded: the
    encoders' publish time, the observer and controller parts, the tick to the next sample,
    in stamp order."""
    encoders, estimates, commands = publish_times(path)
    stamps = sorted(encoders)
    rows = []
    for stamp, after in zip(stamps, stamps[1:], strict=False):
        i = int(np.searchsorted(commands, estimates.get(stamp, 0)))
        if stamp in estimates and i < len(commands):
            rows.append((encoders[stamp], estimates[stamp] - encoders[stamp],
                         int(commands[i]) - estimates[stamp], encoders[after] - encoders[stamp]))
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


def lateness_by_cause(path: str | Path, period_ns: int, worst: int = 5) -> dict[str, Any]:
    """The late answers of a recorded real-time run, counted by cause (module docstring).

    Returns ``samples``, ``late``, per cause ``count``, ``median_ms`` and ``worst_ms`` of
    the answer times (encoders to command) it made late and ``worst_at_s`` (seconds from
    the first sample), and ``worst``: the ``worst`` latest answers as ``(at_s, cause,
    answer_ms)``.
    """
    delays = step_delays(path)
    if not len(delays):
        return {'samples': 0, 'late': 0, 'by_cause': {}, 'worst': []}
    answer = delays[:, 1] + delays[:, 2]
    late = np.flatnonzero(answer > delays[:, 3])
    cause = np.where(delays[late, 3] < period_ns // 2, 0,
                     1 + (delays[late, 2] > delays[late, 1]))
    at_s = (delays[:, 0] - delays[0, 0]) * 1e-9
    by_cause = {}
    for c, name in enumerate(CAUSES):
        mine = late[cause == c]
        if len(mine):
            j = mine[np.argmax(answer[mine])]
            by_cause[name] = {'count': int(len(mine)),
                              'median_ms': float(np.median(answer[mine])) * 1e-6,
                              'worst_ms': float(answer[j]) * 1e-6,
                              'worst_at_s': float(at_s[j])}
    order = np.argsort(answer[late])[::-1][:worst]
    return {'samples': int(len(delays)), 'late': int(len(late)), 'by_cause': by_cause,
            'worst': [(float(at_s[late[i]]), CAUSES[int(cause[i])],
                       float(answer[late[i]]) * 1e-6) for i in order]}


def cause_summary(result: dict[str, Any]) -> str:
    """One line: ``'12 of 15000: controller 9 (worst 48.1 ms at 13.2 s), sim 3 (...)'``."""
    if not result['late']:
        return f"none late of {result['samples']}"
    parts = [f"{name} {c['count']} (worst {c['worst_ms']:.1f} ms at {c['worst_at_s']:.1f} s)"
             for name, c in sorted(result['by_cause'].items(),
                                   key=lambda item: -item[1]['count'])]
    return f"{result['late']} of {result['samples']}: " + ', '.join(parts)
