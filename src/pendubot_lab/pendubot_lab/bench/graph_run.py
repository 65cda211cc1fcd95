"""One graph run of the benchmarks: the lab's three nodes as processes, watched by a probe.

The harness the ``lockstep``, ``realtime``, ``breakdown`` and ``view`` sections of
``scripts/bench.py`` share: `GraphProbe` starts the nodes (this tree's, or another
checkout's: `NodeSet`) and keeps every 1 Hz ``/diagnostics`` report of the sim with each
node's CPU time read from ``/proc/<pid>/stat`` when it came; `span_summary` gives rates,
loop latency and CPU shares between two reports; `run_graph` is one measured run, the
recorder tool optionally attached (`start_recorder`). The options, failure notes and load
notes of those sections are here too.

Graph processes get the executor through ``PENDUBOT_EXECUTOR`` (see
``pendubot_msgs_py.node_tools.spin_node``) and run on a domain of their own, localhost
only. The only extra reader is this process's probe of ``/diagnostics``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import math
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
from typing import Any, TypedDict

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pendubot_controller.law_api import law_values
from pendubot_lab.bench.completeness import check_recording
from pendubot_lab.bench.lateness import lateness_by_cause
from pendubot_lab.rig.isolation import claim_free_domain_id, localhost_only_env
from pendubot_lab.rig.launcher import NODES, GraphOptions, GraphProcesses, checkout_pythonpath
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE
from pendubot_model.param_spec import number
from pendubot_model.run_defaults import sample_period_ns
from pendubot_msgs_py.diagnostics import status_node, status_values
from pendubot_msgs_py.names import DIAGNOSTICS_TOPIC, SIM_NODE
from pendubot_msgs_py.node_tools import EXECUTOR_ENV, EXECUTORS
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS
from pendubot_msgs_py.stamps import stamp_to_ns

CLK_TCK = os.sysconf('SC_CLK_TCK')


class ThesisRun(TypedDict):
    """The `GraphOptions` fields that make a graph the thesis experiment's."""

    mode: str
    mu: float
    disturbance: float


#: The graph as the thesis experiment runs it: the conditional law at its own mu.
THESIS_RUN: ThesisRun = {'mode': 'conditional',
                         'mu': number(law_values('conditional', {}), 'mu'),
                         'disturbance': THESIS_DISTURBANCE}
START_TIMEOUT = 60.0  # [s] wall clock until the sim reports its first step


class NodeSet:
    """Which nodes a graph run starts: this tree's, or those of ``src`` (another checkout).

    ``executor`` goes to the nodes in ``$PENDUBOT_EXECUTOR``; a tree older than that
    variable spins its nodes with ``rclpy.spin`` (the SingleThreadedExecutor) whatever it
    says, so its label names that executor.
    """

    def __init__(self, executor: str, src: Path | None = None) -> None:
        self.executor = executor
        self.src = src
        self.label = 'graph' if src is None else 'graph (baseline)'


class SimReport:
    """One ``/diagnostics`` report of the sim: its values and the probe's CPU readings."""

    def __init__(self, values: dict[str, object], stamp_ns: int, cpu_s: dict[str, float]
                 ) -> None:
        """values: the report's values by key, strings (`status_values`)."""
        self.values = values
        self.stamp_ns = stamp_ns
        self.cpu_s = cpu_s

    def number(self, key: str) -> float:
        """The value of ``key`` as a float (nan when the sim does not report it)."""
        try:
            return float(str(self.values[key]))
        except (KeyError, ValueError):
            return math.nan


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] a process has used so far (nan once it is gone)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return math.nan
    fields = stat[stat.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


class GraphProbe:
    """The graph's three processes plus a probe of the sim's ``/diagnostics`` reports.

    Every report is kept together with each node's CPU time read when it arrived, so
    rates and CPU shares over any span of reports follow from two of them.
    """

    def __init__(self, opts: GraphOptions, nodes: NodeSet, order: tuple[str, ...] = NODES,
                 start_delay: float = 0.0) -> None:
        """order: the nodes to start, in this order, ``start_delay`` s apart."""
        self.log = tempfile.TemporaryFile('w+')
        self.graph = GraphProcesses(opts, order, stdout=self.log.fileno())
        self._start_delay = start_delay
        self.graph.env[EXECUTOR_ENV] = nodes.executor
        if nodes.src is not None:
            self.graph.env['PYTHONPATH'] = checkout_pythonpath(
                nodes.src, self.graph.env.get('PYTHONPATH', ''))
        self.reports: list[SimReport] = []
        #: other processes whose CPU time the reports keep (name -> pid), e.g. a recorder
        self.extra_pids: dict[str, int] = {}
        self._namespace = opts.namespace
        # a baseline tree's sim may name its status by its fully qualified node name
        self._sim_fqn = '/' + '/'.join(p for p in (opts.namespace.strip('/'), SIM_NODE) if p)
        self._domain_id = opts.domain_id

    def __enter__(self) -> GraphProbe:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self._domain_id)
        self.node = Node('bench_graph_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                      DIAGNOSTICS_QOS)
        self.graph.start(self._start_delay)
        return self

    def __exit__(self, *exc: object) -> None:
        self.codes = self.graph.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.log.seek(0)
        self.output = self.log.read()
        self.log.close()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if (status_node(status, self._namespace) == SIM_NODE
                    or status.name == self._sim_fqn):
                pids = {**self.graph.pids(), **self.extra_pids}
                cpu = {name: cpu_seconds(pid) for name, pid in pids.items()}
                self.reports.append(SimReport(
                    status_values(status), stamp_to_ns(msg.header.stamp), cpu))

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the probe until ``done()``; RuntimeError after ``timeout`` s or a death."""
        self.graph.spin_until(self.executor, done, timeout, what)

    def measure(self, warmup: float, seconds: float) -> tuple[SimReport, SimReport,
                                                              list[SimReport]]:
        """Wait ``warmup`` s after the first step, then ``seconds`` s more.

        Returns the reports that open and close the measured span and every report in it
        after the first (each covers the second before it).
        """
        self.spin_until(lambda: any(r.number('step') > 0 for r in self.reports),
                        START_TIMEOUT, 'the first step')
        first = next(i for i, r in enumerate(self.reports) if r.number('step') > 0)
        t_first = self.reports[first].stamp_ns

        def reached(t_ns: float) -> bool:
            return any(r.stamp_ns >= t_ns for r in self.reports)

        def index_after(t_ns: float) -> int:  # once reached
            return next(i for i, r in enumerate(self.reports) if r.stamp_ns >= t_ns)

        self.spin_until(lambda: reached(t_first + warmup * 1e9), warmup + 10.0,
                        'the end of the warm-up')
        start = index_after(t_first + warmup * 1e9)
        t_start = self.reports[start].stamp_ns
        self.spin_until(lambda: reached(t_start + (seconds - 0.5) * 1e9), seconds + 10.0,
                        'the end of the measurement')
        end = index_after(t_start + (seconds - 0.5) * 1e9)
        return self.reports[start], self.reports[end], self.reports[start + 1:end + 1]


def span_summary(graph: GraphProcesses, start: SimReport, end: SimReport,
                 window: list[SimReport]) -> dict[str, Any]:
    """Rates, latency and CPU shares between two reports of the sim."""
    wall_s = (end.stamp_ns - start.stamp_ns) * 1e-9
    steps = end.number('step') - start.number('step')
    late = end.number('late_samples') - start.number('late_samples')
    medians = [v for v in (r.number('loop_latency_us_median') for r in window)
               if math.isfinite(v)]
    p99s = [v for v in (r.number('loop_latency_us_p99') for r in window) if math.isfinite(v)]
    summary = {
        'completed': True,
        'seconds': wall_s,
        'steps': int(steps),
        'steps_per_s': steps / wall_s,
        'late_samples': int(late) if math.isfinite(late) else late,
        'late_share': late / steps if steps > 0 else math.nan,
        'latency_us_median': statistics.median(medians) if medians else math.nan,
        'latency_us_p99': statistics.median(p99s) if p99s else math.nan,
        'latency_us_p99_worst': max(p99s) if p99s else math.nan,
    }
    for name in (n for n in end.cpu_s if n in start.cpu_s):  # the nodes, a recorder
        used = end.cpu_s[name] - start.cpu_s[name]
        summary[f'cpu_{name}'] = used / wall_s  # share of one core
    return summary


def start_recorder(domain_id: int, output: Path, sim_time: bool,
                   src: Path | None = None) -> subprocess.Popen:
    """``scripts/record.py`` (this tree's, or that of the checkout ``src``) recording the rig
    to ``output``, until SIGINT."""
    env = localhost_only_env(domain_id)
    if src is not None:
        env['PYTHONPATH'] = checkout_pythonpath(src, env.get('PYTHONPATH', ''))
    return subprocess.Popen(
        [sys.executable, '-m', 'pendubot_lab.tools.record', '--output', str(output),
         '--domain-id', str(domain_id), '--no-csv', *(['--sim-time'] if sim_time else [])],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True, env=env)


def has_recorder_tool(nodes: NodeSet) -> bool:
    """Whether the nodes' tree has the recorder tool `start_recorder` runs."""
    return nodes.src is None or (
        nodes.src / 'src/pendubot_lab/pendubot_lab/tools/record.py').is_file()


def stop_recorder(recorder: subprocess.Popen) -> None:
    recorder.send_signal(signal.SIGINT)
    try:
        recorder.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(recorder.pid, signal.SIGKILL)
        recorder.wait()


#: The name under which a run's summary has the recorder's CPU share (``cpu_recorder``).
RECORDER_CPU = 'recorder'
#: [s] after the first step, a graph run with the recorder attached is measured from this
#: on at the earliest: by then the recorder has joined
#: (`pendubot_lab.recording.recorder.Recorder`).
RECORDER_JOIN_S = 5.0


def run_graph(clock: str, rate: float, nodes: NodeSet, warmup: float, seconds: float,
              domain_id: int, record: bool = False) -> dict[str, Any]:
    """One graph run; on failure ``completed`` is False and ``error`` says why.

    record: with the recorder tool of the nodes' tree attached (a lockstep sim waits for it
    before step 0); in real time the recording gives ``lateness`` (`lateness_by_cause`, the
    whole run), in lockstep ``recording``, whether it holds every step (`check_recording`).
    """
    opts = GraphOptions(clock=clock, rate=rate, domain_id=domain_id, **THESIS_RUN)
    if record:
        opts.node_params = {SIM_NODE: {'wait_for_recorders': 1}} if clock == 'lockstep' else {}
    probe = GraphProbe(opts, nodes)
    recorder = None
    if record:  # measured once the recorder has joined the rig (its gate takes about 3.5 s)
        warmup = max(warmup, RECORDER_JOIN_S)
    try:
        with probe, tempfile.TemporaryDirectory() as tmp:
            if record:
                recorder = start_recorder(domain_id, Path(tmp) / 'bench', clock == 'lockstep',
                                          nodes.src)
                probe.extra_pids[RECORDER_CPU] = recorder.pid
            try:
                start, end, window = probe.measure(warmup, seconds)
                summary = span_summary(probe.graph, start, end, window)
            finally:
                if recorder is not None:
                    stop_recorder(recorder)
            if record and clock == 'realtime':
                summary['lateness'] = lateness_by_cause(Path(tmp) / 'bench',
                                                        sample_period_ns(rate))
            elif record:
                summary['recording'] = check_recording(Path(tmp) / 'bench',
                                                       sample_period_ns(rate))
    except RuntimeError as err:
        return {'completed': False, 'error': f'{err}; output: {probe.output[-1500:]}'}
    summary['clean_stop'] = (all(code == 0 for code in probe.codes.values())
                             and 'Traceback' not in probe.output)
    if not summary['clean_stop']:
        summary['error'] = f'exit codes {probe.codes}; output: {probe.output[-1500:]}'
        # This tree's nodes must stop cleanly; a baseline's may not (an older spin_node
        # could die of a callback publishing on the context a signal had shut down), which
        # leaves its measurement, taken before the stop, valid.
        summary['completed'] = nodes.src is not None
    return summary


def median_of(runs: list[dict], key: str) -> float:
    """The median of ``key`` over the completed runs that have a number there (nan: none)."""
    values = [run[key] for run in runs if run.get('completed') and key in run]
    values = [v for v in values if isinstance(v, (int, float)) and not math.isnan(v)]
    return statistics.median(values) if values else math.nan


def progress(section: str, text: str) -> None:
    """One line on stderr: the section, ``text`` and the machine's load averages."""
    load = ' '.join(f'{v:.2f}' for v in os.getloadavg())
    print(f'[{section}] {text} (load {load})', file=sys.stderr, flush=True)


def prepare_domain() -> int:
    """Claim a domain for this invocation; this process's probe discovers on it too."""
    domain_id = claim_free_domain_id()
    os.environ.update(localhost_only_env(domain_id))
    return domain_id


#: The keys of the nodes' CPU shares in a run's summary.
CPU_KEYS = ('cpu_pendubot_sim', 'cpu_pendubot_observer', 'cpu_pendubot_controller')


def add_graph_arguments(parser: argparse.ArgumentParser, executors_help: str) -> None:
    """Options the lockstep and realtime sections share."""
    parser.add_argument('--executors', nargs='+', choices=EXECUTORS, help=executors_help)
    parser.add_argument('--warmup', type=float, help='[s] after the first step (3, quick 1)')


def node_sets(args: argparse.Namespace, default: list[str]) -> list[NodeSet]:
    """This tree's nodes with each executor of ``--executors`` (else ``default``), then the
    baseline's with each of ``--baseline-executors``."""
    sets = [NodeSet(executor) for executor in args.executors or default]
    if args.baseline is not None:
        sets += [NodeSet(executor, args.baseline.resolve())
                 for executor in args.baseline_executors]
    return sets


def load_note(loads: list[float]) -> str:
    """The note on the 1 min load averages ``loads`` seen at the runs."""
    return (f'load average (1 min) at the runs: median {statistics.median(loads):.2f}, '
            f'range {min(loads):.2f}-{max(loads):.2f} ({os.cpu_count()} cores)')


def failure_notes(rows: list[dict], label_key: str) -> list[str]:
    """Notes on the failed runs of ``rows`` and on the nodes that died at a run's stop."""
    notes = [f"failed {row[label_key]}/{row['executor']}: {failed.get('error', '')[-300:]}"
             for row in rows for failed in row['runs'] if not failed.get('completed')]
    for row in rows:
        unclean = sum(1 for run in row['runs']
                      if run.get('completed') and not run.get('clean_stop', True))
        if unclean:
            notes.append(f"{row[label_key]}/{row['executor']}: a node died at the stop in "
                         f"{unclean} of {len(row['runs'])} runs (after the measurement)")
    return notes

