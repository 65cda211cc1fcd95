"""Whether a lockstep recording the benchmark made holds every step from where it joined.

The ``lockstep`` section records its ``graph + recorder`` runs and checks each recording
here: a recorder attached to a running lockstep rig has every message of every sample topic
from the step it joined on (the sim waits for it), up to where it was stopped. It is stopped
while the rig runs on, and the nodes send it their messages a batch at a time
(`pendubot_msgs_py.record_feed`), so at its end a topic may lack the last few steps (at
most a batch) that another has.

`check_recording` reads the recording once: the stamps of the ``JointState`` topics and of
``controller_state`` must run one period apart with no gap, all from the same first step;
every topic's sequence numbers (its publisher's) must run on with no gap, which also counts
a ``motor_voltage`` command missing; every topic must reach to within `END_SLACK` steps of
the longest; and the recorder's own count of lost messages (its metadata) must be zero.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message
import yaml

from pendubot_lab.recording.reading import SAMPLE_TOPICS, read_messages
from pendubot_msgs_py.controller_state import parse_controller_state
from pendubot_msgs_py.names import CONTROLLER_STATE_TOPIC, MOTOR_VOLTAGE_TOPIC
from pendubot_msgs_py.record_feed import FEED_BATCH
from pendubot_msgs_py.wire import header_stamp_ns

#: Steps at the end of a recording that may lack a topic's message: the recorder stopped
#: while a node's last batch was on its way (`check_recording`).
END_SLACK = FEED_BATCH


def stamp_gaps(stamps: Iterable[int], period_ns: int) -> int:
    """Steps missing between the sorted ``stamps`` [ns] of one topic, ``period_ns`` [ns] a
    step (a stamp repeated or off the grid counts as one gap)."""
    gaps = 0
    last = None
    for stamp in stamps:
        if last is not None and stamp != last + period_ns:
            gaps += max(1, (stamp - last) // period_ns - 1)
        last = stamp
    return gaps


def sequence_gaps(sequences: Iterable[int]) -> int:
    """Messages missing between a publisher's ``sequences`` (in the order recorded; a number
    lower than the one before starts a new publisher, e.g. a restarted node)."""
    gaps = 0
    last = None
    for sequence in sequences:
        if last is not None and sequence > last + 1:
            gaps += sequence - last - 1
        last = sequence
    return gaps


def lost_counts(bag: Path) -> dict[str, int]:
    """The recorder's count of lost messages per topic from a bag's ``metadata.yaml``
    (empty for a single MCAP file or a bag without them)."""
    metadata = bag / 'metadata.yaml'
    if not metadata.is_file():
        return {}
    info = yaml.safe_load(metadata.read_text()) or {}
    custom = (info.get('rosbag2_bagfile_information') or {}).get('custom_data') or {}
    return {key.removeprefix('lost_messages.'): int(value) for key, value in custom.items()
            if key.startswith('lost_messages.')}


def check_recording(bag: str | Path, period_ns: int) -> dict[str, Any]:
    """The completeness of a lockstep recording (module docstring) at ``period_ns`` [ns].

    Returns ``complete`` (bool), ``steps`` (the ``true_state`` samples), ``first_ns``
    [ns], and per sample topic its message count (``counts``), its gaps (``gaps``) and
    ``lost`` (the recorder's own count); ``problems`` says what is wrong, in words. The
    sequence numbers are those the recorder stored (0 for all: none known, no gap).
    """
    stamps: dict[str, list[int]] = {topic: [] for topic in SAMPLE_TOPICS}
    sequences: dict[str, list[int]] = {topic: [] for topic in SAMPLE_TOPICS}
    for channel, _schema, msg in read_messages(bag, on_truncated=lambda err: None):
        topic = channel.topic.rsplit('/', 1)[-1]
        if topic not in stamps:
            continue
        sequences[topic].append(msg.sequence)
        if topic == MOTOR_VOLTAGE_TOPIC:
            stamps[topic].append(0)  # no stamp: counted only
        elif topic == CONTROLLER_STATE_TOPIC:
            state = parse_controller_state(deserialize_message(msg.data, DiagnosticStatus))
            stamps[topic].append(int(state['stamp_ns']))
        else:
            stamps[topic].append(header_stamp_ns(msg.data))
    counts = {topic: len(values) for topic, values in stamps.items()}
    steps = max(counts.values())
    stamped = {t: sorted(v) for t, v in stamps.items() if t != MOTOR_VOLTAGE_TOPIC}
    gaps = {t: stamp_gaps(v, period_ns) for t, v in stamped.items()}
    firsts = {t: v[0] for t, v in stamped.items() if v}
    lost = lost_counts(Path(bag))
    problems = [f'{t}: {n} steps missing' for t, n in gaps.items() if n]
    missing = {t: sequence_gaps(v) for t, v in sequences.items()}
    problems += [f'{t}: {n} messages missing (sequence numbers)' for t, n in missing.items()
                 if n]
    problems += [f'{t}: no message' for t, n in counts.items() if not n]
    if len(set(firsts.values())) > 1:
        problems.append(f'the topics begin at different steps: {firsts}')
    problems += [f'{t}: {n} messages for {steps} steps' for t, n in counts.items()
                 if n and n < steps - END_SLACK]
    problems += [f'{t}: {n} lost' for t, n in lost.items() if n]
    return {'complete': not problems, 'steps': steps, 'first_ns': min(firsts.values(),
                                                                     default=None),
            'counts': counts, 'gaps': gaps, 'lost': lost, 'problems': problems}
