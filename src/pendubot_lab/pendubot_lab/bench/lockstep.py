"""The ``lockstep`` section of ``scripts/bench.py``: the full lockstep graph and the ring.

Steps per second of the full lockstep graph (the thesis run: conditional mode, -1.6 V,
500 Hz), from steady state: counted between two of the sim's 1 Hz ``/diagnostics`` reports
(its step counter and wall-clock stamp) after a warm-up, not from start-up
(`graph_run.GraphProbe`). Ring runs with the graph's QoS (``LOOP_QOS``) and executor are
interleaved with the graph runs, so the ratio graph / ring compares runs made under the
same load; so are runs of the graph with the recorder tool of its tree attached
(``graph + recorder``).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from typing import Any

from pendubot_lab.bench import ring as bench_ring
from pendubot_lab.bench.graph_run import (
    CPU_KEYS,
    RECORDER_CPU,
    NodeSet,
    add_graph_arguments,
    failure_notes,
    has_recorder_tool,
    load_note,
    median_of,
    node_sets,
    prepare_domain,
    progress,
    run_graph,
)
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_model.run_defaults import SAMPLE_RATE_HZ
from pendubot_msgs_py.node_tools import EXECUTORS
from pendubot_msgs_py.qos import LOOP_DEPTH

HELP = 'full graph in lockstep at 500 Hz (steps/s) and its ratio to the bare ring'
#: Goal: the graph with the recorder keeps at least this share of the graph's steps/s (the
#: ratio of the medians of the interleaved repeats), every recording complete.
RECORDER_GOAL = 0.75
#: Label of the graph with the recorder tool attached.
RECORDED = 'graph + recorder'
#: Label of the ring on the lab nodes' message path (serialized bytes) with /clock.
BYTES_RING = 'bytes ring'
COLUMNS = [
    ('loop', 'loop'), ('executor', 'executor'), ('steps_per_s', 'steps/s (median)'),
    ('steps_per_s_min', 'min'), ('steps_per_s_max', 'max'),
    ('real_time_factor', 'x real time'), ('ratio_to_graph', 'recorded/graph'),
    ('ratio_to_ring', 'graph/ring'),
    ('ratio_to_bytes_ring', 'graph/bytes ring'),
    ('round_trip_us_median', 'round trip us (median)'), ('round_trip_us_p99', 'p99 us'),
    ('cpu_us_per_step', 'cpu us/step'), ('cpu_pendubot_sim', 'cpu sim'),
    ('cpu_pendubot_observer', 'cpu obs'), ('cpu_pendubot_controller', 'cpu ctrl'),
    ('cpu_recorder', 'cpu rec'), ('ratio_to_graph_repeats', 'recorded/graph per repeat'),
    ('recorder_goal_met', f'>= {RECORDER_GOAL:g}'), ('recordings_complete', 'complete'),
    ('failed_runs', 'failed runs'),
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_graph_arguments(parser, 'default: all')
    parser.add_argument('--rate', type=float, default=SAMPLE_RATE_HZ, help='sample rate [Hz]')
    parser.add_argument('--seconds', type=float, help='[s] measured per run (10, quick 2)')
    parser.add_argument('--ring-steps', type=int, help='timed ring steps (5000, quick 500)')


def recorded_label(nodes: NodeSet) -> str:
    """The row label of ``nodes`` with the recorder attached."""
    return RECORDED if nodes.src is None else f'{RECORDED} (baseline)'


def run(args: argparse.Namespace) -> dict[str, Any]:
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
                with_recorder.update(recording_summary(recorded_runs[nodes.label]))
                with_recorder['recorder_goal_met'] = (
                    'yes' if with_recorder['ratio_to_graph'] >= RECORDER_GOAL
                    and with_recorder['all_recordings_complete'] else 'no')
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
        "'cpu rec': the recorder process's share of one core; 'complete': the recordings "
        'that hold every message of every step from the one the recorder joined at '
        f"(pendubot_lab.bench.completeness); '>= {RECORDER_GOAL:g}': recorded/graph at least "
        'that, every recording complete.',
        load_note(loads),
    ]
    notes += failure_notes(rows, 'loop')
    notes += [f"{row['loop']}: incomplete recordings: {'; '.join(row['recording_problems'][:5])}"
              for row in rows if row.get('recording_problems')]
    config = {'repeats': repeats, 'warmup_s': warmup, 'seconds': seconds, 'rate_hz': args.rate,
              'ring_steps': ring_steps, 'quick': quick, 'load_1min': loads,
              'baseline': None if args.baseline is None else str(args.baseline)}
    return {'columns': COLUMNS, 'rows': rows, 'config': config, 'notes': notes}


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


def recording_summary(recorded: list[dict]) -> dict[str, Any]:
    """How many of the recorded runs' recordings are complete (``recordings_complete``,
    as text ``'3/3'``; ``all_recordings_complete``), and what was wrong with the others
    (``recording_problems``)."""
    checks = [run['recording'] for run in recorded if run.get('completed')
              and 'recording' in run]
    complete = sum(1 for check in checks if check['complete'])
    problems = [problem for check in checks for problem in check['problems']]
    return {'recordings_complete': f'{complete}/{len(recorded)}',
            'all_recordings_complete': bool(recorded) and complete == len(recorded),
            'recording_problems': problems}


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
