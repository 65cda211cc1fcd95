"""The ``realtime`` section of ``scripts/bench.py``: the real-time graph at 500 Hz and 1 kHz.

Achieved sample rate, share of late samples (a sample due before any command answered the
previous one, the sim's ``late_samples``), loop latency (encoders publish to the command's
arrival at the sim, measured by the sim and reported per 1 s window on ``/diagnostics``)
and the CPU use of each node (from ``/proc/<pid>/stat`` over the measured window), from
`graph_run.run_graph`; one more run per rate with the recorder attached puts each late
answer down to its cause (`lateness`), and the bare ring paced at the same rates
(`ring_paced`) shows what scheduling and DDS alone lose.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from typing import Any

from pendubot_lab.bench.graph_run import (
    CPU_KEYS,
    NodeSet,
    add_graph_arguments,
    failure_notes,
    load_note,
    median_of,
    node_sets,
    prepare_domain,
    progress,
    run_graph,
)
from pendubot_lab.bench.lateness import cause_summary
from pendubot_lab.bench.ring_paced import paced_ring_row, run_paced_ring
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_msgs_py.node_tools import EXECUTORS

HELP = 'real-time graph at 500 Hz and 1 kHz: rate, late samples, latency, CPU'
COLUMNS = [
    ('rate_hz', 'rate Hz'), ('nodes', 'nodes'), ('executor', 'executor'),
    ('achieved_hz', 'achieved Hz'), ('late_percent', 'late %'),
    ('late_goal_percent', 'goal %'), ('latency_us_median', 'latency us (median)'),
    ('latency_us_p99', 'p99 us'), ('latency_us_p99_worst', 'p99 worst 1 s'),
    ('cpu_pendubot_sim', 'cpu sim'), ('cpu_pendubot_observer', 'cpu obs'),
    ('cpu_pendubot_controller', 'cpu ctrl'), ('meets_goal', 'goal met'),
    ('ring_late_percent', 'ring late %'), ('late_to_ring', 'late/ring'),
    ('beside_ring', 'beside the ring'), ('late_repeats', 'late % per repeat: graph/ring'),
    ('failed_runs', 'failed runs'), ('late_by_cause', 'late by cause (with a recorder)'),
]
#: Goals: share of late samples [%] per rate [Hz].
LATE_GOALS = {500.0: 0.2, 1000.0: 1.0}
#: Goal beside the bare ring: the graph's late share (the median of the interleaved runs) at
#: most this many times the ring's ...
RING_FACTOR = 1.3
#: ... or at most this many percentage points above it (where the ring's is near 0).
RING_MARGIN_PP = 0.2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_graph_arguments(parser, f'default: the default of the nodes, {EXECUTORS[0]}')
    parser.add_argument('--rates', nargs='+', type=float, default=sorted(LATE_GOALS))
    parser.add_argument('--seconds', type=float, help='[s] measured per run (30, quick 3)')


def run(args: argparse.Namespace) -> dict[str, Any]:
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
    for row, (rate, nodes), config_runs in zip(rows, configs, runs, strict=True):
        if nodes.src is None:
            row.update(beside_ring(config_runs, ring_runs[rate]))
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
        f"beside the ring: the graph's late % (median) at most {RING_FACTOR:g} times the "
        f"bare ring's (median, the same invocation), or at most {RING_MARGIN_PP:g} "
        "percentage points above it; 'late/ring': the ratio of the medians; per repeat: each "
        "repeat's graph run and the ring run after it.",
        load_note(loads),
    ]
    notes += failure_notes(rows, 'nodes')
    config = {'repeats': repeats, 'warmup_s': warmup, 'seconds': seconds, 'quick': quick,
              'load_1min': loads,
              'baseline': None if args.baseline is None else str(args.baseline)}
    return {'columns': COLUMNS, 'rows': rows, 'config': config, 'notes': notes}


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


def beside_ring(graph: list[dict], ring: list[dict]) -> dict[str, Any]:
    """The graph's late share beside the bare ring's, both runs of one invocation
    (interleaved, repeat by repeat): ``ring_late_percent`` (median), ``late_to_ring`` (the
    ratio of the medians), ``beside_ring`` ('yes' if the graph's median is at most
    `RING_FACTOR` times the ring's or `RING_MARGIN_PP` points above it) and
    ``late_repeats`` (each repeat's pair, text)."""
    def percent(run: dict) -> float:
        return 100 * run['late_share'] if run.get('completed') else math.nan

    graph_pct = [percent(run) for run in graph]
    ring_pct = [percent(run) for run in ring]
    done_graph = [v for v in graph_pct if math.isfinite(v)]
    done_ring = [v for v in ring_pct if math.isfinite(v)]
    if not done_graph or not done_ring:
        return {'beside_ring': '-', 'late_repeats': '-'}
    g, r = statistics.median(done_graph), statistics.median(done_ring)
    met = g <= RING_FACTOR * r or g - r <= RING_MARGIN_PP
    return {'ring_late_percent': r, 'late_to_ring': g / r if r > 0 else math.inf,
            'beside_ring': 'yes' if met else 'no',
            'late_repeats': ', '.join(f'{a:.2f}/{b:.2f}'
                                      for a, b in zip(graph_pct, ring_pct, strict=False))}
