"""Benchmark section ``view``: does the live view slow the loop?

Steps per second of the lockstep graph (the thesis run at 500 Hz, counted between two of
the sim's ``/diagnostics`` reports after a warm-up, as in ``lockstep``) in four
configurations, and the real-time graph's share of late samples in two, all run
interleaved so that changes of the machine's load hit all alike:

- ``graph``: the three nodes alone;
- ``graph + view``: with the live view (the ``view`` tool) running, no client connected;
- ``graph + view + client``: with a Foxglove protocol client connected and subscribed to
  what the layout (docs/foxglove_layout.json) shows: the scene, ``true_state``,
  ``joint_states``, ``controller_state`` and ``/diagnostics``;
- ``graph + view + client (scene only)``: the client watches the 3D scene only (the view
  reads the viewers' feeds ``view/true_state`` and ``view/joint_states`` for it, and sends
  40 scenes a second);
- ``realtime graph`` and ``realtime graph + view + client``: the graph at the real-time rate
  (``--clock realtime``, `REALTIME_RATE_HZ`), alone and with the view and a client of the
  layout's topics: the share of late samples (the sim's ``late_samples`` over its ``step``,
  a sample due before any command answered the one before it) and the achieved rate.

With ``--baseline TREE`` the client rows run once more with the view of another checkout
(``graph + baseline view + client ...``; the graph is this tree's), interleaved with the
others, for before/after numbers from one invocation.

The ratios compare each lockstep row with the ``graph + view`` row (with / without a client)
and with the graph alone, and each real-time row's achieved rate with the real-time graph
alone's, from runs of the same invocation.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
from pathlib import Path
import re
import signal
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

from pendubot_lab.bench.graph_run import (
    THESIS_RUN,
    GraphProbe,
    NodeSet,
    cpu_seconds,
    load_note,
    median_of,
    prepare_domain,
    progress,
    span_summary,
)
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_lab.rig.launcher import GraphOptions, checkout_pythonpath, executable, start_child
from pendubot_lab.view.client import FoxgloveClient
from pendubot_lab.view.live_view import DEFAULT_MAX_RATE
from pendubot_msgs_py.node_tools import EXECUTORS

HELP = ('lockstep steps/s and real-time late samples with the live view, with and without a '
        'connected Foxglove client')
LAYOUT_TOPICS = ('/scene', '/true_state', '/joint_states', '/controller_state', '/diagnostics')
#: [Hz] the real-time rows' sample rate (the thesis rate)
REALTIME_RATE_HZ = 500.0
REALTIME = 'realtime graph'
#: configuration -> its clock and the topics its client subscribes to (None: no view, ():
#: no client)
KINDS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    'graph': ('lockstep', None), 'graph + view': ('lockstep', ()),
    'graph + view + client': ('lockstep', LAYOUT_TOPICS),
    'graph + view + client (scene only)': ('lockstep', ('/scene',)),
    REALTIME: ('realtime', None), f'{REALTIME} + view + client': ('realtime', LAYOUT_TOPICS)}
#: configurations run with the baseline's view too (``--baseline``)
BASELINE_KINDS = ('graph + view + client', 'graph + view + client (scene only)',
                  f'{REALTIME} + view + client')
BASELINE_LABEL = 'baseline view'
COLUMNS = [
    ('config', 'configuration'), ('steps_per_s', 'steps/s (median)'),
    ('steps_per_s_min', 'min'), ('steps_per_s_max', 'max'),
    ('ratio_to_view', 'ratio to graph + view'), ('ratio_to_graph', 'ratio to graph'),
    ('late_percent', 'late % (median)'), ('late_percent_min', 'min'),
    ('late_percent_max', 'max'), ('cpu_us_per_step', 'nodes cpu us/step'),
    ('cpu_view', 'cpu view'),
    ('client_messages_per_s', 'client msgs/s'), ('failed_runs', 'failed runs'),
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--warmup', type=float, help='[s] after the first step (3, quick 1)')
    parser.add_argument('--seconds', type=float, help='[s] measured per run (10, quick 2)')


class ClientThread(threading.Thread):
    """A Foxglove protocol client in a thread of its own, subscribed to ``topics``."""

    def __init__(self, url: str, topics: tuple[str, ...]) -> None:
        super().__init__(daemon=True)
        self.url, self.topics = url, topics
        self.subscribed = threading.Event()
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.client: FoxgloveClient | None = None

    def run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as err:  # noqa: BLE001 (reported by the run)
            self.error = err
            self.subscribed.set()

    async def _main(self) -> None:
        self.client = FoxgloveClient(self.url)
        await self.client.connect()
        await self.client.wait(lambda: set(self.topics) <= set(self.client.channels), 30,
                               'the channels')
        await self.client.subscribe(*self.topics)
        self.subscribed.set()
        while not self.stop.is_set():
            await asyncio.sleep(0.05)
        await self.client.close()

    def messages(self) -> int:
        return 0 if self.client is None else sum(len(m) for m in self.client.messages.values())


def baseline_kind(kind: str) -> str:
    return kind.replace('+ view', f'+ {BASELINE_LABEL}')


def view_module(src: Path) -> str:
    """The module whose ``main`` starts the view in the checkout ``src``: the view's console
    entry point has lived in three places."""
    homes = [('pendubot_lab', 'tools/view.py', 'pendubot_lab.tools.view'),
             ('pendubot_msgs_py', 'live_view.py', 'pendubot_msgs_py.live_view')]
    for package, path, module in homes:
        if (src / 'src' / package / package / path).exists():
            return module
    return 'pendubot_lab.live_view'


def start_view(domain_id: int, src: Path | None = None) -> tuple[subprocess.Popen, str]:
    """This tree's view, or that of the checkout ``src``, on a free port; and its URL."""
    env = localhost_only_env(domain_id)
    command = [executable('view', 'pendubot_lab')]
    if src is not None:
        env['PYTHONPATH'] = checkout_pythonpath(src, env.get('PYTHONPATH', ''))
        command = [sys.executable, '-c', f'import sys; from {view_module(src)} import main; '
                   'sys.exit(main())']
    view = start_child(command + ['--port', '0', '--domain-id', str(domain_id)], env,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = view.stdout
    assert out is not None, 'stdout=PIPE gives the view an output pipe'
    for line in out:
        found = re.search(r'to Foxglove on (ws://\S+)', line)
        if found:
            threading.Thread(target=out.read, daemon=True).start()  # drain
            return view, found.group(1)
    raise RuntimeError(f'the view did not start (exit code {view.wait()})')


def stop_view(view: subprocess.Popen) -> None:
    if view.poll() is None:
        os.killpg(view.pid, signal.SIGINT)
        try:
            view.wait(timeout=5)
        except subprocess.TimeoutExpired:
            view.kill()
            view.wait()


def run_one(kind: str, warmup: float, seconds: float, domain_id: int,
            view_src: Path | None = None) -> dict[str, Any]:
    """One run of the configuration ``kind``, with the view of ``view_src`` if given."""
    clock, topics = KINDS[kind]
    opts = GraphOptions(clock=clock, rate=REALTIME_RATE_HZ, domain_id=domain_id, **THESIS_RUN)
    probe = GraphProbe(opts, NodeSet(EXECUTORS[0]))
    view = client = None
    try:
        with probe:
            if topics is not None:
                view, url = start_view(domain_id, view_src)
            if topics:
                client = ClientThread(url, topics)
                client.start()
                client.subscribed.wait(60)
                if client.error is not None:
                    raise RuntimeError(f'client: {client.error}')
            cpu0, msgs0, t0 = (cpu_seconds(view.pid) if view else 0.0,
                               client.messages() if client else 0, time.monotonic())
            start, end, window = probe.measure(warmup, seconds)
            wall = time.monotonic() - t0
            summary = span_summary(probe.graph, start, end, window)
            nodes_cpu = sum(summary[f'cpu_{node}'] for node in probe.graph.procs)
            summary['cpu_us_per_step'] = nodes_cpu / summary['steps_per_s'] * 1e6
            if view is not None:
                summary['cpu_view'] = (cpu_seconds(view.pid) - cpu0) / wall
            if client is not None:
                summary['client_messages_per_s'] = (client.messages() - msgs0) / wall
    except RuntimeError as err:
        return {'completed': False, 'error': f'{err}; output: {probe.output[-1500:]}'}
    finally:
        if client is not None:
            client.stop.set()
            client.join(10)
        if view is not None:
            stop_view(view)
    return summary


def summarise(label: str, kind: str, runs: list[dict]) -> dict[str, Any]:
    """The row ``label`` of the configuration ``kind`` from its runs (ratios left out)."""
    done = [r for r in runs if r.get('completed')]
    rates = [r['steps_per_s'] for r in done]
    row = {'config': label, 'runs': runs, 'failed_runs': len(runs) - len(done),
           'steps_per_s': statistics.median(rates) if rates else math.nan,
           'steps_per_s_min': min(rates, default=math.nan),
           'steps_per_s_max': max(rates, default=math.nan),
           'cpu_us_per_step': median_of(runs, 'cpu_us_per_step'),
           'cpu_view': median_of(runs, 'cpu_view'),
           'client_messages_per_s': median_of(runs, 'client_messages_per_s')}
    late = [100 * r['late_share'] for r in done if math.isfinite(r.get('late_share', math.nan))]
    if KINDS[kind][0] == 'realtime':
        row['late_percent'] = statistics.median(late) if late else math.nan
        row['late_percent_min'] = min(late, default=math.nan)
        row['late_percent_max'] = max(late, default=math.nan)
    else:  # a lockstep sample waits for its answer: never late
        row['late_percent'] = row['late_percent_min'] = row['late_percent_max'] = '-'
    return row


def run(args: argparse.Namespace) -> dict[str, Any]:
    quick = args.quick
    repeats = args.repeats or (1 if quick else 3)
    warmup = args.warmup if args.warmup is not None else (1.0 if quick else 3.0)
    seconds = args.seconds or (2.0 if quick else 10.0)
    domain_id = prepare_domain()
    baseline = getattr(args, 'baseline', None)
    plan = [(kind, kind, None) for kind in KINDS]  # (row, configuration, view tree)
    if baseline is not None:
        plan += [(baseline_kind(kind), kind, baseline.resolve()) for kind in BASELINE_KINDS]
    runs: dict[str, list[dict]] = {row: [] for row, _, _ in plan}
    loads = []
    for repeat in range(repeats):
        for label, kind, view_src in plan:
            loads.append(os.getloadavg()[0])
            result = run_one(kind, warmup, seconds, domain_id, view_src)
            runs[label].append(result)
            state = 'FAILED'
            if result.get('completed'):
                state = f"{result['steps_per_s']:.0f} steps/s"
                if KINDS[kind][0] == 'realtime':
                    state += f", {100 * result['late_share']:.2f} % late"
            progress('view', f'run {repeat + 1}/{repeats} {label}: {state}')
    rows = [summarise(row, kind, runs[row]) for row, kind, _ in plan]
    by = {row['config']: row for row in rows}
    for row, (_, kind, _) in zip(rows, plan, strict=True):
        if KINDS[kind][0] == 'realtime':
            row['ratio_to_view'] = '-'
            row['ratio_to_graph'] = row['steps_per_s'] / by[REALTIME]['steps_per_s']
        else:
            row['ratio_to_view'] = row['steps_per_s'] / by['graph + view']['steps_per_s']
            row['ratio_to_graph'] = row['steps_per_s'] / by['graph']['steps_per_s']
    notes = [
        f'{repeats} run(s) per row, interleaved; the thesis run at 500 Hz, in lockstep or in '
        f'real time (the realtime rows: steps/s is the achieved rate, its ratio is to the '
        f'realtime graph alone), {seconds:g} s measured after a {warmup:g} s warm-up; the '
        f"client subscribes to {', '.join(LAYOUT_TOPICS)} (or the scene only); late %: share "
        'of samples due before any command answered the one before (median, min, max over '
        'the runs); nodes cpu us/step: CPU time of the three nodes per step (median over the '
        'runs); cpu view: share of one core; client msgs/s: what the client received '
        f'(the view sends at most {DEFAULT_MAX_RATE:g} a second and topic).',
        load_note(loads),
    ]
    notes += [f"failed {row['config']}: {r.get('error', '')[-300:]}"
              for row in rows for r in row['runs'] if not r.get('completed')]
    config = {'repeats': repeats, 'warmup_s': warmup, 'seconds': seconds, 'quick': quick,
              'load_1min': loads, 'topics': list(LAYOUT_TOPICS),
              'baseline': None if baseline is None else str(baseline)}
    return {'columns': COLUMNS, 'rows': rows, 'config': config, 'notes': notes}
