"""Graph benchmarks: the lab's three nodes as processes, in lockstep and in real time.

``lockstep`` (section of ``scripts/bench.py``)
    Steps per second of the full lockstep graph (the thesis run: conditional mode, -1.6 V,
    500 Hz), from steady state: counted between two of the sim's 1 Hz ``/diagnostics``
    reports (its step counter and wall-clock stamp) after a warm-up, not from start-up.
    Ring runs with the graph's QoS (``LOOP_QOS``) and executor are interleaved with the
    graph runs, so the ratio graph / ring compares runs made under the same load.
``realtime``
    The real-time graph at 500 Hz and 1 kHz: achieved sample rate, share of late samples (a
    sample due before any command answered the previous one, the sim's ``late_samples``),
    loop latency (encoders publish to the command's arrival at the sim, measured by the sim
    and reported per 1 s window on ``/diagnostics``) and the CPU use of each node (from
    ``/proc/<pid>/stat`` over the measured window).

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
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pendubot_lab.bench import ring as bench_ring
from pendubot_lab.bench.lateness import cause_summary, lateness_by_cause
from pendubot_lab.bench.ring_paced import paced_ring_row, run_paced_ring
from pendubot_lab.rig.isolation import claim_free_domain_id, localhost_only_env
from pendubot_lab.rig.launcher import NODES, GraphOptions, GraphProcesses, checkout_pythonpath
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, sample_period_ns
from pendubot_msgs_py.diagnostics import status_node, status_values
from pendubot_msgs_py.names import DIAGNOSTICS_TOPIC, SIM_NODE
from pendubot_msgs_py.node_tools import EXECUTOR_ENV, EXECUTORS
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS, LOOP_DEPTH
from pendubot_msgs_py.stamps import stamp_to_ns

CLK_TCK = os.sysconf('SC_CLK_TCK')
#: The graph as the thesis experiment runs it.
THESIS_RUN = {'mode': 'conditional', 'mu': 0.25, 'disturbance': -1.6}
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

    def __init__(self, values: dict[str, str], stamp_ns: int, cpu_s: dict[str, float]) -> None:
        self.values = values
        self.stamp_ns = stamp_ns
        self.cpu_s = cpu_s

    def number(self, key: str) -> float:
        """The value of ``key`` as a float (nan when the sim does not report it)."""
        try:
            return float(self.values[key])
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

        def index_after(t_ns: float) -> int | None:
            return next((i for i, r in enumerate(self.reports) if r.stamp_ns >= t_ns), None)

        self.spin_until(lambda: index_after(t_first + warmup * 1e9) is not None,
                        warmup + 10.0, 'the end of the warm-up')
        start = index_after(t_first + warmup * 1e9)
        t_start = self.reports[start].stamp_ns
        self.spin_until(lambda: index_after(t_start + (seconds - 0.5) * 1e9) is not None,
                        seconds + 10.0, 'the end of the measurement')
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
    whole run).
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
    values = [run[key] for run in runs if run.get('completed') and key in run]
    values = [v for v in values if isinstance(v, (int, float)) and not math.isnan(v)]
    return statistics.median(values) if values else math.nan


def progress(section: str, text: str) -> None:
    load = ' '.join(f'{v:.2f}' for v in os.getloadavg())
    print(f'[{section}] {text} (load {load})', file=sys.stderr, flush=True)


def prepare_domain() -> int:
    """Claim a domain for this invocation; this process's probe discovers on it too."""
    domain_id = claim_free_domain_id()
    os.environ.update(localhost_only_env(domain_id))
    return domain_id


# --- section lockstep ------------------------------------------------------------------------

LOCKSTEP_HELP = 'full graph in lockstep at 500 Hz (steps/s) and its ratio to the bare ring'
#: Label of the graph with the recorder tool attached.
RECORDED = 'graph + recorder'
#: Label of the ring on the lab nodes' message path (serialized bytes) with /clock.
BYTES_RING = 'bytes ring'
LOCKSTEP_COLUMNS = [
    ('loop', 'loop'), ('executor', 'executor'), ('steps_per_s', 'steps/s (median)'),
    ('steps_per_s_min', 'min'), ('steps_per_s_max', 'max'),
    ('real_time_factor', 'x real time'), ('ratio_to_graph', 'recorded/graph'),
    ('ratio_to_ring', 'graph/ring'),
    ('ratio_to_bytes_ring', 'graph/bytes ring'),
    ('round_trip_us_median', 'round trip us (median)'), ('round_trip_us_p99', 'p99 us'),
    ('cpu_us_per_step', 'cpu us/step'), ('cpu_pendubot_sim', 'cpu sim'),
    ('cpu_pendubot_observer', 'cpu obs'), ('cpu_pendubot_controller', 'cpu ctrl'),
    ('cpu_recorder', 'cpu rec'), ('ratio_to_graph_repeats', 'recorded/graph per repeat'),
    ('failed_runs', 'failed runs'),
]
CPU_KEYS = ('cpu_pendubot_sim', 'cpu_pendubot_observer', 'cpu_pendubot_controller')


def add_graph_arguments(parser: argparse.ArgumentParser, executors_help: str) -> None:
    """Options the lockstep and realtime sections share."""
    parser.add_argument('--executors', nargs='+', choices=EXECUTORS, help=executors_help)
    parser.add_argument('--warmup', type=float, help='[s] after the first step (3, quick 1)')


def add_lockstep_arguments(parser: argparse.ArgumentParser) -> None:
    add_graph_arguments(parser, 'default: all')
    parser.add_argument('--rate', type=float, default=SAMPLE_RATE_HZ, help='sample rate [Hz]')
    parser.add_argument('--seconds', type=float, help='[s] measured per run (10, quick 2)')
    parser.add_argument('--ring-steps', type=int, help='timed ring steps (5000, quick 500)')


def recorded_label(nodes: NodeSet) -> str:
    """The row label of ``nodes`` with the recorder attached."""
    return RECORDED if nodes.src is None else f'{RECORDED} (baseline)'


def node_sets(args: argparse.Namespace, default: list[str]) -> list[NodeSet]:
    sets = [NodeSet(executor) for executor in args.executors or default]
    if args.baseline is not None:
        sets += [NodeSet(executor, args.baseline.resolve())
                 for executor in args.baseline_executors]
    return sets


def run_lockstep(args: argparse.Namespace) -> dict[str, Any]:
    """Graph and ring runs for every executor (and the baseline), interleaved."""
    quick = args.quick
    repeats = args.repeats or (1 if quick else 5)
    warmup = args.warmup if args.warmup is not None else (1.0 if quick else 3.0)
    seconds = args.seconds or (2.0 if quick else 10.0)
    ring_steps = args.ring_steps or (500 if quick else 5000)
    domain_id = prepare_domain()
    ring_env = localhost_only_env(domain_id)
    sets = node_sets(args, list(EXECUTORS))
    ring_executors = sorted({nodes.executor for nodes in sets}, key=EXECUTORS.index)
    graph_runs: dict[str, list[dict]] = {nodes.label + nodes.executor: [] for nodes in sets}
    # the graph with its tree's recorder tool attached, for the default executor
    recorded = [n for n in sets if n.executor == EXECUTORS[0] and has_recorder_tool(n)]
    recorded_runs: dict[str, list[dict]] = {nodes.label: [] for nodes in recorded}
    # The transport limit of the issue: the bare ring, message objects, same executor and QoS;
    # beside it the ring on the lab nodes' own message path with the whole protocol.
    ring_kinds = {'ring': {'clock': False, 'wire': False},
                  BYTES_RING: {'clock': True, 'wire': True}}
    ring_runs: dict[tuple[str, str], list[dict]] = {
        (kind, executor): [] for kind in ring_kinds for executor in ring_executors}
    loads = []
    for repeat in range(repeats):  # interleaved, so drifts of the machine's load hit all alike
        for nodes in sets:
            loads.append(os.getloadavg()[0])
            run = run_graph('lockstep', args.rate, nodes, warmup, seconds, domain_id)
            graph_runs[nodes.label + nodes.executor].append(run)
            state = f"{run['steps_per_s']:.0f} steps/s" if run['completed'] else 'FAILED'
            progress('lockstep', f'run {repeat + 1}/{repeats} {nodes.label} {nodes.executor}: '
                                 f'{state}')
        for nodes in recorded:
            run = run_graph('lockstep', args.rate, nodes, warmup, seconds, domain_id,
                            record=True)
            recorded_runs[nodes.label].append(run)
            state = f"{run['steps_per_s']:.0f} steps/s" if run['completed'] else 'FAILED'
            progress('lockstep', f'run {repeat + 1}/{repeats} {recorded_label(nodes)} '
                                 f'{nodes.executor}: {state}')
        for (kind, executor), kind_runs in ring_runs.items():
            ring_config = {'executor': executor, 'reliability': 'reliable', 'depth': LOOP_DEPTH,
                           **ring_kinds[kind]}
            ring = bench_ring.run_ring(ring_config, ring_steps, ring_steps // 10, ring_env)
            kind_runs.append(ring)
            state = f"{ring['steps_per_s']:.0f} steps/s" if ring['completed'] else 'FAILED'
            progress('lockstep', f'run {repeat + 1}/{repeats} {kind} {executor}: {state}')
    rings = {key: lockstep_row(key[0], key[1], runs, args.rate)
             for key, runs in ring_runs.items()}
    rows = []
    for executor in ring_executors:
        rows += [rings[kind, executor] for kind in ring_kinds]
        for nodes in (n for n in sets if n.executor == executor):
            row = lockstep_row(nodes.label, executor, graph_runs[nodes.label + executor],
                               args.rate)
            row['ratio_to_ring'] = row['steps_per_s'] / rings['ring', executor]['steps_per_s']
            row['ratio_to_bytes_ring'] = (row['steps_per_s']
                                          / rings[BYTES_RING, executor]['steps_per_s'])
            rows.append(row)
            if nodes in recorded:
                with_recorder = lockstep_row(recorded_label(nodes), executor,
                                             recorded_runs[nodes.label], args.rate)
                with_recorder['ratio_to_graph'] = with_recorder['steps_per_s'] / row[
                    'steps_per_s']
                with_recorder.update(repeat_ratios(recorded_runs[nodes.label],
                                                   graph_runs[nodes.label + executor]))
                rows.append(with_recorder)
    notes = [
        f'{repeats} run(s) per row, interleaved; graph: the thesis run at {args.rate:g} Hz, '
        f'{seconds:g} s measured after a {warmup:g} s warm-up; ring: {ring_steps} steps, '
        f'reliable, depth {LOOP_DEPTH} (LOOP_QOS); graph/ring: against the ring with the '
        f"same executor; '{BYTES_RING}': the ring on the lab nodes' message path (serialized "
        'bytes, raw subscriptions) with /clock to use_sim_time peers, the whole protocol.',
        "graph 'round trip': encoders publish to the motor_voltage arrival, the sim's own "
        "measurement (median over 1 s windows); 'cpu': share of one core; 'cpu us/step': "
        'all three nodes.',
        f"'{RECORDED}': the same graph with scripts/record.py --sim-time of its tree attached "
        "(the sim waits for it and never runs far ahead of it); 'recorded/graph': its "
        "steps/s over the graph's without it, measured in the same interleaved runs; 'per "
        "repeat': the "
        "median (min-max) of each repeat's recorded run over the graph's run beside it; "
        "'cpu rec': the recorder process's share of one core.",
        load_note(loads),
    ]
    notes += failure_notes(rows, 'loop')
    config = {'repeats': repeats, 'warmup_s': warmup, 'seconds': seconds, 'rate_hz': args.rate,
              'ring_steps': ring_steps, 'quick': quick, 'load_1min': loads,
              'baseline': None if args.baseline is None else str(args.baseline)}
    return {'columns': LOCKSTEP_COLUMNS, 'rows': rows, 'config': config, 'notes': notes}


def lockstep_row(loop: str, executor: str, runs: list[dict], rate: float) -> dict[str, Any]:
    done = [run for run in runs if run.get('completed')]
    rates = [run['steps_per_s'] for run in done]
    row: dict[str, Any] = {'loop': loop, 'executor': executor, 'runs': runs,
                           'failed_runs': len(runs) - len(done)}
    row['steps_per_s'] = statistics.median(rates) if rates else math.nan
    row['steps_per_s_min'] = min(rates, default=math.nan)
    row['steps_per_s_max'] = max(rates, default=math.nan)
    row['real_time_factor'] = row['steps_per_s'] / rate
    if loop in ('ring', BYTES_RING):
        row['round_trip_us_median'] = median_of(runs, 'round_trip_us_median')
        row['round_trip_us_p99'] = median_of(runs, 'round_trip_us_p99')
        return row
    row['round_trip_us_median'] = median_of(runs, 'latency_us_median')
    row['round_trip_us_p99'] = median_of(runs, 'latency_us_p99')
    for key in (*CPU_KEYS, f'cpu_{RECORDER_CPU}'):
        row[key] = median_of(runs, key)
    per_step = [sum(run[key] for key in CPU_KEYS) / run['steps_per_s'] * 1e6 for run in done]
    row['cpu_us_per_step'] = statistics.median(per_step) if per_step else math.nan
    return row


def repeat_ratios(recorded: list[dict], graph: list[dict]) -> dict[str, Any]:
    """Each repeat's recorded run over the graph's run of the same repeat: median, min, max
    (``ratio_to_graph_repeat_median`` ...) and ``ratio_to_graph_repeats``, as text."""
    ratios = [r['steps_per_s'] / g['steps_per_s'] for r, g in zip(recorded, graph, strict=True)
              if r.get('completed') and g.get('completed')]
    if not ratios:
        return {'ratio_to_graph_repeats': '-'}
    low, mid, high = min(ratios), statistics.median(ratios), max(ratios)
    return {'ratio_to_graph_repeat_median': mid, 'ratio_to_graph_repeat_min': low,
            'ratio_to_graph_repeat_max': high,
            'ratio_to_graph_repeats': f'{mid:.2f} ({low:.2f}-{high:.2f})'}


def load_note(loads: list[float]) -> str:
    return (f'load average (1 min) at the runs: median {statistics.median(loads):.2f}, '
            f'range {min(loads):.2f}-{max(loads):.2f} ({os.cpu_count()} cores)')


def failure_notes(rows: list[dict], label_key: str) -> list[str]:
    notes = [f"failed {row[label_key]}/{row['executor']}: {failed.get('error', '')[-300:]}"
             for row in rows for failed in row['runs'] if not failed.get('completed')]
    for row in rows:
        unclean = sum(1 for run in row['runs']
                      if run.get('completed') and not run.get('clean_stop', True))
        if unclean:
            notes.append(f"{row[label_key]}/{row['executor']}: a node died at the stop in "
                         f"{unclean} of {len(row['runs'])} runs (after the measurement)")
    return notes


# --- section realtime ------------------------------------------------------------------------

REALTIME_HELP = 'real-time graph at 500 Hz and 1 kHz: rate, late samples, latency, CPU'
REALTIME_COLUMNS = [
    ('rate_hz', 'rate Hz'), ('nodes', 'nodes'), ('executor', 'executor'),
    ('achieved_hz', 'achieved Hz'), ('late_percent', 'late %'),
    ('late_goal_percent', 'goal %'), ('latency_us_median', 'latency us (median)'),
    ('latency_us_p99', 'p99 us'), ('latency_us_p99_worst', 'p99 worst 1 s'),
    ('cpu_pendubot_sim', 'cpu sim'), ('cpu_pendubot_observer', 'cpu obs'),
    ('cpu_pendubot_controller', 'cpu ctrl'), ('meets_goal', 'goal met'),
    ('failed_runs', 'failed runs'), ('late_by_cause', 'late by cause (with a recorder)'),
]
#: Goals: share of late samples [%] per rate [Hz].
LATE_GOALS = {500.0: 0.2, 1000.0: 1.0}


def add_realtime_arguments(parser: argparse.ArgumentParser) -> None:
    add_graph_arguments(parser, f'default: the default of the nodes, {EXECUTORS[0]}')
    parser.add_argument('--rates', nargs='+', type=float, default=sorted(LATE_GOALS))
    parser.add_argument('--seconds', type=float, help='[s] measured per run (30, quick 3)')


def run_realtime(args: argparse.Namespace) -> dict[str, Any]:
    """Each rate and node set ``repeats`` times, interleaved."""
    quick = args.quick
    repeats = args.repeats or 1
    warmup = args.warmup if args.warmup is not None else (1.0 if quick else 3.0)
    seconds = args.seconds or (3.0 if quick else 30.0)
    domain_id = prepare_domain()
    configs = [(rate, nodes) for rate in args.rates for nodes in node_sets(args, [EXECUTORS[0]])]
    runs: list[list[dict]] = [[] for _ in configs]
    ring_runs: dict[float, list[dict]] = {rate: [] for rate in args.rates}
    loads = []
    for repeat in range(repeats):
        for (rate, nodes), config_runs in zip(configs, runs, strict=True):
            loads.append(os.getloadavg()[0])
            run = run_graph('realtime', rate, nodes, warmup, seconds, domain_id)
            config_runs.append(run)
            state = (f"{run['steps_per_s']:.1f} Hz, {100 * run['late_share']:.2f} % late"
                     if run['completed'] else 'FAILED')
            progress('realtime', f'run {repeat + 1}/{repeats} {rate:g} Hz {nodes.label} '
                                 f'{nodes.executor}: {state}')
        for rate in args.rates:
            run = run_paced_ring(rate, seconds, warmup, localhost_only_env(domain_id))
            ring_runs[rate].append(run)
            state = f"{100 * run['late_share']:.2f} % late" if run['completed'] else 'FAILED'
            progress('realtime', f'run {repeat + 1}/{repeats} {rate:g} Hz bare ring: {state}')
    rows = [realtime_row(rate, nodes, config_runs)
            for (rate, nodes), config_runs in zip(configs, runs, strict=True)]
    for row, (rate, nodes) in zip(rows, configs, strict=True):
        if nodes.src is not None:
            continue  # a baseline tree's nodes: headline rows only
        run = run_graph('realtime', rate, nodes, warmup, seconds, domain_id, record=True)
        row['late_by_cause'] = (cause_summary(run['lateness']) if run.get('lateness')
                                else 'FAILED')
        row['lateness'] = run.get('lateness') or run.get('error')
        progress('realtime', f'{rate:g} Hz with a recorder, late by cause: '
                             f"{row['late_by_cause']}")
    rows += [paced_ring_row(rate, ring) for rate, ring in ring_runs.items()]
    notes = [
        f'{repeats} run(s) per row of {seconds:g} s after a {warmup:g} s warm-up (the thesis '
        'run: swing-up, then balance); late: a sample due before any command answered the '
        'one before it.',
        'latency: encoders publish to the arrival of the answering command at the sim (a '
        'late answer counts from the sample it answers); median and p99 are medians over 1 s '
        "windows, 'p99 worst 1 s' the largest; cpu: share of one core.",
        'late by cause: one more run per rate with scripts/record.py attached; from the '
        'publish times it recorded, each late answer (command published more than a period '
        'after its sample) is put down to the part that took longest: the sim (its tick '
        'behind the sample time), the observer or the controller; over the whole run, '
        'swing-up included (pendubot_lab.bench.lateness).',
        "bare ring: the three bare processes of 'bench.py ring' on the nodes' message path, "
        "QoS and executor, the sim's sends paced by a wall-clock timer at the rate: what "
        'scheduling and DDS alone lose on this machine (pendubot_lab.bench.ring_paced).',
        load_note(loads),
    ]
    notes += failure_notes(rows, 'nodes')
    config = {'repeats': repeats, 'warmup_s': warmup, 'seconds': seconds, 'quick': quick,
              'load_1min': loads,
              'baseline': None if args.baseline is None else str(args.baseline)}
    return {'columns': REALTIME_COLUMNS, 'rows': rows, 'config': config, 'notes': notes}


def realtime_row(rate: float, nodes: NodeSet, runs: list[dict]) -> dict[str, Any]:
    done = [run for run in runs if run.get('completed')]
    row: dict[str, Any] = {'rate_hz': rate, 'nodes': nodes.label, 'executor': nodes.executor,
                           'runs': runs, 'failed_runs': len(runs) - len(done)}
    row['achieved_hz'] = median_of(runs, 'steps_per_s')
    row['late_percent'] = 100 * median_of(runs, 'late_share')
    for key in ('latency_us_median', 'latency_us_p99') + CPU_KEYS:
        row[key] = median_of(runs, key)
    row['latency_us_p99_worst'] = max((r['latency_us_p99_worst'] for r in done),
                                      default=math.nan)
    goal = LATE_GOALS.get(rate)
    row['late_goal_percent'] = '-' if goal is None else goal
    row['meets_goal'] = ('-' if goal is None or not done
                         else 'yes' if row['late_percent'] < goal else 'no')
    return row
