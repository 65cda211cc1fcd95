"""The fault tests' graph run and checks.

`FaultRun` is a `testkit.graph.GraphRun` that also keeps the newest ``/diagnostics`` status
of every node, can record ``encoders`` and ``motor_voltage``, writes the nodes' output to a
log file, and kills, stops and restarts single nodes.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
import re
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_lab.loop.closed_loop import Trajectory
from pendubot_lab.rig.launcher import NODES, GraphOptions, GraphProcesses
from pendubot_msgs_py.diagnostics import status_node, status_values
from pendubot_msgs_py.names import (
    DIAGNOSTICS_TOPIC,
    ENCODERS_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    SIM_NODE,
)
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS, RECORD_QOS
from pendubot_msgs_py.stamps import stamp_to_ns

from testkit.graph import GraphRun
from testkit.waiting import after, wait_until

DT_NS = 2_000_000  # the sample period at 500 Hz [ns]
#: Words that must never appear in a node's output.
CRASH_WORDS = re.compile(r'Traceback|Exception|Error:|Segmentation')


def realtime(**kw: object) -> GraphOptions:
    """The thesis experiment in real time: conditional integrator, -1.6 V disturbance.

    The nodes run at niceness -10, as a lab PC runs its control loop at a raised priority:
    these tests are about faults made on purpose, not about what other jobs on a busy
    machine do to a 2 ms loop.
    """
    kw.setdefault('mode', 'conditional')
    kw.setdefault('disturbance', -1.6)
    kw.setdefault('nice', -10)
    return GraphOptions(clock='realtime', **kw)


class FaultRun(GraphRun):
    """A graph under test with diagnostics, optional loop-topic recording and a log file.

    record_loop: also record (stamp_ns, effort[0]) of ``encoders`` and (wall time,
    voltage) of ``motor_voltage``; record_controller: record ``controller_state`` (a
    lockstep loop may run faster than a probe takes two messages a step on a busy machine,
    and the sim's reliable writer keeps only the last 2000). setup(node): called with the
    probe node before the graph starts (e.g. to create a test client that the lockstep sim
    waits for). autostart=False: start the graph later, with `start`.
    """

    PROBE_NAME = 'fault_test_probe'

    def __init__(self, opts: GraphOptions, log_path: Path, order: tuple[str, ...] = NODES,
                 start_delay: float = 0.0, record_loop: bool = False,
                 record_controller: bool = True,
                 setup: Callable[[Node], None] | None = None, autostart: bool = True) -> None:
        super().__init__(opts, order, start_delay, record_controller, autostart)
        self.log_path = log_path
        self._log = open(log_path, 'w')  # noqa: SIM115 (closed in __exit__)
        self.graph = GraphProcesses(self.graph.opts, order, stdout=self._log)
        self.record_loop = record_loop
        self.setup = setup
        self.diagnostics: dict[str, DiagnosticStatus] = {}  # node base name -> newest
        self.encoders: list[tuple[int, float]] = []
        self.sim_snapshots: list[tuple[int, float, float]] = []  # (step, q1, q2)
        self.voltages: list[tuple[float, float]] = []

    def _subscribe_more(self) -> None:
        sub = self.node.create_subscription
        sub(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, DIAGNOSTICS_QOS)
        if self.record_loop:
            sub(JointState, ENCODERS_TOPIC, self._on_encoders, RECORD_QOS)
            sub(Float64, MOTOR_VOLTAGE_TOPIC, self._on_voltage, RECORD_QOS)
        if self.setup is not None:
            self.setup(self.node)

    def spin_a_little(self, seconds: float = 0.01) -> None:
        """Spin the probe for up to `seconds`, taking whatever has come."""
        self.executor.spin_until_future_complete(Future(), timeout_sec=seconds)

    def __exit__(self, *exc: object) -> None:
        try:
            super().__exit__(*exc)
        finally:
            self._log.close()

    # ---------------------------------------------------------------- recording
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status_node(status, self.graph.opts.namespace or '')
            if node is None:
                continue
            self.diagnostics[node] = status
            if node == SIM_NODE:
                v = status_values(status)
                if {'step', 'q1', 'q2'} <= v.keys():
                    self.sim_snapshots.append((int(v['step']), float(v['q1']), float(v['q2'])))

    def _on_encoders(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        self.encoders.append((stamp_to_ns(stamp), msg.effort[0]))

    def _on_voltage(self, msg: Float64) -> None:
        self.voltages.append((time.monotonic(), msg.data))

    def status(self, node: str) -> DiagnosticStatus | None:
        """Newest /diagnostics status of a node of this graph (by its base name)."""
        return self.diagnostics.get(node)

    def diag(self, node: str) -> dict[str, object]:
        """Newest /diagnostics values of a node, as numbers where they are numbers."""
        status = self.status(node)
        return {} if status is None else status_values(status, typed=True)

    def wait_diag(self, node: str, done: Callable[[dict[str, object]], bool], timeout: float,
                  what: str) -> dict[str, object]:
        self.spin_until(lambda: done(self.diag(node)), timeout, what)
        return self.diag(node)

    def spin_for(self, seconds: float) -> None:
        """Spin the probe for a while (wall clock), failing early if a node died."""
        self.spin_until(after(seconds), seconds + 5, 'time to pass')

    def spin_allowing_dead(self, seconds: float) -> None:
        """Spin the probe for a while although a node is dead (on purpose)."""
        wait_until(after(seconds), seconds + 5, lambda: self.spin_a_little(0.02))

    def wait_allowing_dead(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the probe until done(), although a node is dead (on purpose)."""
        assert wait_until(done, timeout, lambda: self.spin_a_little(0.02)), \
            f'timed out after {timeout} s waiting for {what}'

    # ---------------------------------------------------------------- faults
    def kill(self, node: str, sig: signal.Signals = signal.SIGKILL) -> int:
        """Send sig to a node; for a deadly signal wait until it has exited (its code)."""
        proc = self.graph.procs[node]
        self.graph.note_segments(force=True)  # what it leaves is removed before a restart
        os.kill(proc.pid, sig)
        if sig in (signal.SIGSTOP, signal.SIGCONT):
            return 0
        return proc.wait(timeout=10)

    def restart(self, node: str) -> None:
        self.graph.start_node(node)

    def alive(self) -> dict[str, int]:
        """pid of every node that is running."""
        return {n: p.pid for n, p in self.graph.procs.items() if p.poll() is None}

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors='replace')


def assert_no_crash_in(log: str) -> None:
    bad = [line for line in log.splitlines() if CRASH_WORDS.search(line)]
    assert not bad, 'a node reported an exception:\n' + '\n'.join(bad[:20])


def assert_undriven_from(run: FaultRun, since_ns: int, samples: int = 100) -> None:
    """Every sample stamped after since_ns shows 0 V applied (waits for ``samples`` of them).

    since_ns: realtime sample time [ns], this machine's clock (``time.time_ns()``). Counted
    by stamp, as the probe may take its encoders some way behind the loop on a busy machine.
    """
    run.wait_allowing_dead(
        lambda: sum(s > since_ns for s, _ in run.encoders[-2 * samples:]) >= samples, 15,
        f'{samples} samples after the motor should have stopped')
    applied = [v for s, v in run.encoders if s > since_ns]
    assert all(v == 0.0 for v in applied), 'the motor is still driven'


def phases_after(run: GraphRun, t0_ns: int) -> list[str]:
    """The controller's phases (each run of equal phases once) from stamp t0_ns on."""
    out: list[str] = []
    for c in run.controller:
        if c['stamp_ns'] >= t0_ns and (not out or out[-1] != c['phase']):
            out.append(c['phase'])
    return out


def phases_start(run: GraphRun, t0_ns: int, phase: str) -> int:
    """Stamp of the first controller state in `phase` from t0_ns on."""
    return next(c['stamp_ns'] for c in run.controller
                if c['stamp_ns'] >= t0_ns and c['phase'] == phase)


def first_balance_after(run: GraphRun, t0_ns: int) -> int:
    """Stamp of the first balance sample from t0_ns on."""
    return phases_start(run, t0_ns, 'balance')


def assert_follows(run: GraphRun, ref: Trajectory, what: str, tol: float = 1e-9,
                   min_share: float = 0.25) -> int:
    """Every recorded true_state sample equals the in-process loop's at its stamp.

    Compared by stamp, so that samples a busy probe missed do not count against the graph;
    returns how many were compared (at least min_share of the reference).
    """
    stamps = np.array([s for s, _ in run.states], dtype=np.int64)
    x = np.array([x for _, x in run.states])
    k = stamps // DT_NS
    inside = k < len(ref.t)
    assert np.all(stamps == k * DT_NS), 'a stamp off the sample grid'
    assert inside.sum() >= min_share * len(ref.t), \
        f'only {inside.sum()} of {len(ref.t)} samples seen'
    assert np.all(np.diff(stamps) > 0), 'stamps not increasing'
    err = np.max(np.abs(x[inside] - ref.x[k[inside]]))
    assert err <= tol, f'{what}: the graph left the in-process loop by {err:.3g}'
    return int(inside.sum())


def assert_diagnostics_follow(run: FaultRun, ref: Trajectory, what: str) -> int:
    """The sim's /diagnostics snapshots (step, q1, q2) equal the in-process loop's exactly.

    A check independent of the probe keeping up with a fast lockstep loop: the values are
    printed with repr, so they round-trip. Returns how many snapshots past step 0 were
    compared.
    """
    compared = 0
    for step, q1, q2 in run.sim_snapshots:
        if 0 < step < len(ref.t):
            assert (q1, q2) == (ref.x[step, 0], ref.x[step, 2]), f'{what}: step {step}'
            compared += 1
    return compared


def seconds_seen(run: FaultRun, cap: float = 30.0) -> float:
    """Simulated seconds up to the newest sample or sim snapshot seen (at most cap)."""
    steps = [step for step, _, _ in run.sim_snapshots] + [run.states[-1][0] // DT_NS]
    return min(max(steps) * DT_NS * 1e-9, cap)
