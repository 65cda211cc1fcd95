"""Breakdown benchmark: what each of the lab's nodes adds to one lockstep step.

The lockstep graph runs with its observer, its controller or both replaced by the bare
ring's roles (``pendubot_lab.bench.ring`` with ``--clock --wire``: they take the message, build the
answer and publish it, on ``/clock`` time and as serialized bytes like the lab's nodes, and
compute nothing), driven by the lab's sim. Next to them runs the bare ring with ``/clock``
on the same message path (the ring's sim too). A node's cost per step is the step time
with it minus the step time with its stand-in:

    sim        = (lab sim, ring observer, ring controller) - bare ring
    observer   = (lab sim, lab observer, ring controller)  - (lab sim, ring, ring)
    controller = (lab sim, ring observer, lab controller)  - (lab sim, ring, ring)

and the sum of the parts is compared with the full graph. In these runs the ring
controller echoes the estimated q1 as the voltage, so the sim's ``max_command`` is raised
(the arm spins; that costs the sim nothing). Steps per second are measured as in the
lockstep section, from the sim's ``/diagnostics`` after a warm-up; each lab node's CPU time
per step from ``/proc`` over the same span (steadier than the differences on a busy
machine). With ``--baseline TREE`` every variant runs once more with the lab nodes of that
checkout (rows marked ``(baseline)``; the stand-ins and the bare ring are this tree's),
interleaved.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys
import time
from typing import Any

from pendubot_lab.bench import ring as bench_ring
from pendubot_lab.bench.graph_run import (
    THESIS_RUN,
    GraphProbe,
    NodeSet,
    load_note,
    prepare_domain,
    progress,
    span_summary,
)
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_lab.rig.launcher import GraphOptions, start_child
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE
from pendubot_msgs_py.node_tools import EXECUTORS
from pendubot_msgs_py.qos import LOOP_DEPTH

HELP = "what each lab node adds to a lockstep step, against the ring's stand-ins"
#: The ring configuration the stand-ins use: the graph's executor, QoS and message path, on
#: /clock time.
STAND_IN = {'executor': EXECUTORS[0], 'reliability': 'reliable', 'depth': LOOP_DEPTH,
            'clock': True, 'wire': True}
#: (label, observer, controller): which node is the lab's ('lab') or a stand-in ('ring').
VARIANTS = (
    ('lab sim + stand-ins', 'ring', 'ring'),
    ('lab sim + lab observer', 'lab', 'ring'),
    ('lab sim + lab controller', 'ring', 'lab'),
    ('full graph', 'lab', 'lab'),
)
BARE_RING = 'bare ring'
BASELINE_MARK = ' (baseline)'
#: The lab's nodes whose CPU time per step is reported (row key cpu_us_<node>).
LAB_NODES = (SIM_NODE, OBSERVER_NODE, CONTROLLER_NODE)
COLUMNS = [
    ('loop', 'loop'), ('steps_per_s', 'steps/s (median)'), ('us_per_step', 'us/step'),
    ('node', 'node'), ('adds_us_per_step', 'adds us/step'),
    *((f'cpu_us_{node}', f"{node.removeprefix('pendubot_')} CPU us/step")
      for node in LAB_NODES),
    ('failed_runs', 'failed runs'),
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--warmup', type=float, help='[s] after the first step (2, quick 1)')
    parser.add_argument('--seconds', type=float, help='[s] measured per run (6, quick 2)')
    parser.add_argument('--ring-steps', type=int, help='timed bare-ring steps (5000, quick 500)')


def run_variant(observer: str, controller: str, warmup: float, seconds: float,
                domain_id: int, src: Path | None = None) -> dict[str, Any]:
    """One lockstep run with the lab's sim and the given observer and controller (the lab's
    nodes of this tree, or of the checkout ``src``)."""
    opts = GraphOptions(clock='lockstep', domain_id=domain_id, **THESIS_RUN, node_params={
        SIM_NODE: {'max_command': 1e6, 'lockstep_start_timeout': 5.0}})
    lab = tuple(node for node, kind in ((OBSERVER_NODE, observer), (CONTROLLER_NODE, controller))
                if kind == 'lab')
    roles = [role for role, kind in (('observer', observer), ('controller', controller))
             if kind == 'ring']
    env = localhost_only_env(domain_id)
    # The stand-ins publish their answer at once (no held answer as the lab's nodes have),
    # so the sim starts last, once they have been discovered.
    stand_ins = [start_child(bench_ring.role_command(STAND_IN) + ['--role', role], env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                 for role in roles]
    probe = GraphProbe(opts, NodeSet(EXECUTORS[0], src), order=lab + (SIM_NODE,),
                       start_delay=1.5)
    try:
        time.sleep(1.5)
        with probe:
            start, end, window = probe.measure(warmup, seconds)
            return span_summary(probe.graph, start, end, window)
    except RuntimeError as err:
        return {'completed': False, 'error': str(err)}
    finally:
        bench_ring.stop_roles(stand_ins)


def row_of(loop: str, runs: list[dict]) -> dict[str, Any]:
    """The median steps/s of ``runs`` and each lab node's median CPU time per step [us]."""
    done = [run for run in runs if run.get('completed')]
    rate = statistics.median(run['steps_per_s'] for run in done) if done else math.nan
    row = {'loop': loop, 'runs': runs, 'failed_runs': len(runs) - len(done),
           'steps_per_s': rate, 'us_per_step': 1e6 / rate if done else math.nan}
    for node in LAB_NODES:
        per_step = [run[f'cpu_{node}'] / run['steps_per_s'] * 1e6 for run in done
                    if math.isfinite(run.get(f'cpu_{node}', math.nan))]
        if per_step:
            row[f'cpu_us_{node}'] = statistics.median(per_step)
    return row


def add_parts(rows: dict[str, dict], mark: str = '') -> float:
    """Each node's share (``node``, ``adds_us_per_step``) in the rows of ``VARIANTS`` (their
    labels + ``mark``); returns the sum of the parts [us per step]."""
    ring = rows[BARE_RING]['us_per_step']
    base = rows[VARIANTS[0][0] + mark]['us_per_step']
    parts = {
        VARIANTS[0][0]: ('sim', base - ring),
        VARIANTS[1][0]: ('observer', rows[VARIANTS[1][0] + mark]['us_per_step'] - base),
        VARIANTS[2][0]: ('controller', rows[VARIANTS[2][0] + mark]['us_per_step'] - base),
    }
    for label, (node, adds) in parts.items():
        rows[label + mark].update(node=node, adds_us_per_step=adds)
    full = rows[VARIANTS[-1][0] + mark]
    full.update(node='all three', adds_us_per_step=full['us_per_step'] - ring)
    return ring + sum(adds for _, adds in parts.values())


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Every variant (and the baseline's) and the bare ring ``repeats`` times, interleaved;
    the differences."""
    quick = args.quick
    repeats = args.repeats or (1 if quick else 3)
    warmup = args.warmup if args.warmup is not None else (1.0 if quick else 2.0)
    seconds = args.seconds or (2.0 if quick else 6.0)
    ring_steps = args.ring_steps or (500 if quick else 5000)
    baseline = getattr(args, 'baseline', None)
    trees = [('', None)] + ([] if baseline is None else [(BASELINE_MARK, baseline.resolve())])
    domain_id = prepare_domain()
    labels = [BARE_RING] + [label + mark for mark, _ in trees for label, _, _ in VARIANTS]
    runs: dict[str, list[dict]] = {label: [] for label in labels}
    loads = []
    for repeat in range(repeats):
        loads.append(os.getloadavg()[0])
        ring = bench_ring.run_ring(STAND_IN, ring_steps, ring_steps // 10,
                                   localhost_only_env(domain_id))
        runs[BARE_RING].append(ring)
        state = f"{ring['steps_per_s']:.0f} steps/s" if ring.get('completed') else 'FAILED'
        progress('breakdown', f'run {repeat + 1}/{repeats} {BARE_RING}: {state}')
        for label, observer, controller in VARIANTS:
            for mark, src in trees:
                loads.append(os.getloadavg()[0])
                result = run_variant(observer, controller, warmup, seconds, domain_id, src)
                runs[label + mark].append(result)
                state = (f"{result['steps_per_s']:.0f} steps/s" if result.get('completed')
                         else 'FAILED')
                progress('breakdown', f'run {repeat + 1}/{repeats} {label + mark}: {state}')
    rows = {label: row_of(label, label_runs) for label, label_runs in runs.items()}
    predicted = {mark: add_parts(rows, mark) for mark, _ in trees}
    notes = [
        f'{repeats} run(s) per row, interleaved; lockstep at 500 Hz, {seconds:g} s measured '
        f'after {warmup:g} s; bare ring: {ring_steps} steps with /clock; stand-ins: the '
        f"ring's roles on {STAND_IN['executor']}, LOOP_QOS, /clock time, serialized bytes.",
        f"sum of the parts: {predicted['']:.0f} us/step predicted, "
        f"{rows[VARIANTS[-1][0]]['us_per_step']:.0f} us/step measured for the full graph.",
        load_note(loads),
    ]
    if baseline is not None:
        full, old = rows[VARIANTS[-1][0]], rows[VARIANTS[-1][0] + BASELINE_MARK]
        cpu = ', '.join(
            f"{node.removeprefix('pendubot_')} {full.get(f'cpu_us_{node}', math.nan):.0f} "
            f"(baseline {old.get(f'cpu_us_{node}', math.nan):.0f})" for node in LAB_NODES)
        notes.append(f'full graph, CPU us per step: {cpu}; baseline: {baseline}')
    notes += [f"failed {row['loop']}: {failed.get('error', '')[-300:]}"
              for row in rows.values() for failed in row['runs'] if not failed.get('completed')]
    config = {'repeats': repeats, 'warmup_s': warmup, 'seconds': seconds,
              'ring_steps': ring_steps, 'quick': quick, 'load_1min': loads,
              'predicted_us_per_step': predicted[''],
              'baseline': None if baseline is None else str(baseline)}
    if baseline is not None:
        config['baseline_predicted_us_per_step'] = predicted[BASELINE_MARK]
    return {'columns': COLUMNS, 'rows': list(rows.values()), 'config': config, 'notes': notes}


if __name__ == '__main__':
    sys.exit('run it as: scripts/bench.py breakdown')
