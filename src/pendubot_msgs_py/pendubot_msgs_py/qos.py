"""QoS profiles of the Pendubot lab topics.

``LOOP_QOS`` (``encoders``, ``motor_voltage``, ``joint_states``, ``true_state``)
    reliable, keep-last, volatile. In lockstep exactly one message per topic is in flight,
    so reliability is what guarantees that none is lost; the depth is slack for readers
    that fall behind (a recorder of ``true_state``, a slow step in realtime mode). The ring
    benchmark (``scripts/bench.py ring``) measured no throughput difference between depth 1
    and depth 10, so the deeper queue costs nothing.
``STATE_QOS`` (``controller_state``)
    reliable, keep-last, volatile, deeper: one message per control step is meant to be
    recorded, and analysis readers may be slower than the loop.
``DIAGNOSTICS_QOS`` (``/diagnostics``)
    reliable, keep-last 10, volatile: what ``diagnostic_updater`` and the aggregator use, so
    standard tools see the messages.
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

STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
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
#: disk write) catches up instead of losing samples; the loop itself never waits for it.
RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=RECORD_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
