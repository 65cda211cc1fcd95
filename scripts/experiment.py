#!/usr/bin/env python3
"""Reproduce the thesis experiment (figures 4.3-4.5) from the running graph.

Runs the five cases of the thesis one after another, each from hanging in lockstep on its
own ROS domain (localhost only), records them (MCAP + CSV), and writes fig_4_3.png,
fig_4_4.png, fig_4_5.png, metrics.md and metrics.json to --output.

    scripts/experiment.py                         # the graph, 60 s per case (a few minutes)
    scripts/experiment.py --in-process            # the same cases with the in-process loop
    scripts/experiment.py --duration 10 --output out/quick
    scripts/experiment.py --replot                # figures + metrics from the CSV files
    scripts/experiment.py --sweep mu=0.05,0.1,0.15,0.25,0.5          # in-process
    scripts/experiment.py --sweep disturbance=-2,-1.6,-1,0 --graph   # from the graph
    scripts/experiment.py --sweep counts=1250,5000,20000 --base conditional_mu0.15
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from pendubot_controller.experiment import (
    SWEEP_BASE,
    THESIS_CASES,
    parse_sweep,
    run_experiment,
    run_sweep,
)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--output', type=Path, default=Path('out/experiment'),
                        help='output folder (default out/experiment)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated seconds per case (default 60)')
    parser.add_argument('--in-process', action='store_true',
                        help='run the cases with the in-process loop instead of the graph')
    parser.add_argument('--cases', default=','.join(c.key for c in THESIS_CASES),
                        help='comma-separated case keys (default: all five)')
    parser.add_argument('--sweep', metavar='NAME=V1,V2,...',
                        help='sweep mu, disturbance, rate, counts (encoder counts/rev) or '
                        'epsilon (observer) of the base case')
    parser.add_argument('--base', default=SWEEP_BASE.key,
                        help=f'case a sweep varies (default {SWEEP_BASE.key})')
    parser.add_argument('--graph', action='store_true',
                        help='run a sweep on the graph (default: in-process)')
    parser.add_argument('--replot', action='store_true',
                        help='run nothing: redraw figures and metrics from the CSV files '
                        'already in --output')
    args = parser.parse_args(argv)
    if args.duration <= 0:
        parser.error('--duration must be positive')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    start = time.monotonic()
    if args.sweep:
        name, values = parse_sweep(args.sweep)
        base = {c.key: c for c in THESIS_CASES}.get(args.base)
        if base is None:
            print(f'unknown base case {args.base!r}', file=sys.stderr)
            return 2
        results = run_sweep(name, values, args.output, args.duration, graph=args.graph,
                            base=base)
        print(f'sweep of {name} over {len(results)} values written to {args.output}',
              flush=True)
    else:
        wanted = args.cases.split(',')
        cases = [c for c in THESIS_CASES if c.key in wanted]
        unknown = set(wanted) - {c.key for c in cases}
        if unknown:
            print(f'unknown case(s) {sorted(unknown)}', file=sys.stderr)
            return 2
        run_experiment(args.output, args.duration, args.in_process, cases, reuse=args.replot)
        print(f'wrote {args.output}/metrics.md and the figures', flush=True)
        print((args.output / 'metrics.md').read_text().split('## Definitions')[0])
    print(f'done in {time.monotonic() - start:.0f} s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
