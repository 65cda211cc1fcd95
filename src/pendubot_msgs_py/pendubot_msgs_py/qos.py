"""QoS profiles of the Pendubot lab topics.

``LOOP_QOS`` (``encoders``, ``motor_voltage``, ``joint_states``: their readers)
    reliable, keep-last 10, volatile. In lockstep exactly one message per topic is in
    flight and its one reader is the next node of the loop, so reliability alone guarantees
    that none is lost; the depth is slack for a late step in realtime mode. The ring
    benchmark (``scripts/bench.py ring``) found depth 1 and depth 10 equally fast (within
    the run-to-run spread), so the slack costs nothing.
``LOOP_WRITER_QOS`` (the same topics' publishers)
    the same, keep-last `LOOP_WRITER_DEPTH`: a reliable keep-last writer drops its oldest
    message once its history is full, delivered or not, so the history must hold every
    message a recorder may still lack. In lockstep the sim runs at most
    ``recorder_window`` (at most `MAX_RECORDER_WINDOW`) steps ahead of the slowest recorder,
    so a deeper history than that loses nothing; in real time it is slack for a recorder
    that falls behind for a moment.
``RECORDER_PROGRESS_QOS`` (``recorder_progress``)
    reliable, keep-last 10, volatile: only the newest report matters, and reliability makes
    sure it arrives.
``RECORD_QOS`` (``true_state``, ``controller_state`` and every reader that records them)
    reliable, keep-last 2000 (4 s at 500 Hz), volatile: a recorder that falls behind for a
    moment catches up instead of losing samples; in real time the loop never waits for it
    (in lockstep it waits, see ``LOOP_WRITER_QOS``).
    ``STATE_QOS`` is the same profile under the name of the interface description.
``VIEW_QOS`` (``view/true_state``, ``view/joint_states``)
    best effort, keep-last 1, volatile: a viewer wants the newest sample, and a best-effort
    writer keeps nothing to resend for it.
``POLL_QOS`` (readers that no executor spins, `pendubot_msgs_py.node_tools.take_serialized`)
    best effort, keep-last 1: DDS holds only the newest sample until its reader takes it
    (the live view, the starter's status line).
``DIAGNOSTICS_QOS`` (``/diagnostics``)
    reliable, keep-last 10, volatile, as ``diagnostic_updater`` publishes, so standard tools
    (aggregator, monitors) see the messages.

``ROBOT_DESCRIPTION_QOS`` (``robot_description``)
    reliable, keep-last 1, transient local: published once, kept for every subscriber that
    comes later (as robot_state_publisher publishes it).

A reliable writer also serves best-effort readers, so any of these topics can be watched
with a best-effort subscription.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Depth of ``LOOP_QOS``; see the module docstring for how it was chosen.
LOOP_DEPTH = 10

LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOOP_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: The largest ``recorder_window`` [steps] of a lockstep sim; see `LOOP_WRITER_DEPTH`.
MAX_RECORDER_WINDOW = 500
#: Depth of ``LOOP_WRITER_QOS``: twice `MAX_RECORDER_WINDOW`, 2 s at 500 Hz.
LOOP_WRITER_DEPTH = 2 * MAX_RECORDER_WINDOW

LOOP_WRITER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOOP_WRITER_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

RECORDER_PROGRESS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Depth of ``RECORD_QOS``: 4 s of samples at 500 Hz.
RECORD_DEPTH = 2000

#: ``true_state`` and ``controller_state``, and every reader that records them: reliable
#: with a deep history, so a recorder that falls behind for a moment (a busy machine, a
#: disk write) catches up instead of losing samples (in lockstep the sim also waits for it).
RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=RECORD_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: ``controller_state`` (and ``true_state``): the recording profile.
STATE_QOS = RECORD_QOS

#: ``view/true_state`` and ``view/joint_states`` (`pendubot_msgs_py.view_feed`): best effort,
#: keep-last 1, so a viewer never makes the publisher keep or resend anything.
VIEW_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

#: Polled readers (no callback, taken when their owner wants the newest sample): the viewers'
#: profile, best effort (a reliable writer serves them too), keep-last 1.
POLL_QOS = VIEW_QOS

#: ``robot_description``: the newest description, kept for late subscribers.
ROBOT_DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
