"""Robustness benchmark of the balance laws (none, integral, conditional mu 0.25 / 0.15).

Each criterion (model inaccuracy, encoder resolution, torque noise, amplifier response,
delay, perturbations) varies one rig setting; every level runs each law from hanging
(energy swing-up, thesis disturbance -1.6 V in balance) over an ensemble, and writes
robustness_<criterion>.png, robustness.md and robustness.json to --output.

    scripts/robustness.py                              # 4 runs x 20 s per condition
    scripts/robustness.py --criteria delay,model --runs 8 --duration 40
    scripts/robustness.py --dask-scheduler tcp://10.0.0.5:8786 --runs 32   # a cluster
    scripts/robustness.py --law conditional --criteria delay   # one more law, a line of its own

A bad option value or an --output that cannot be written is refused before anything starts
(one line, exit status 2).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from pendubot_lab.cli.option_refusals import LabArgumentParser, check_output, check_range, refuse
from pendubot_lab.cli.parameter_checks import check_law
from pendubot_lab.cli.shared_options import add_pool_options
from pendubot_lab.loop.ensemble import lab_executor
from pendubot_lab.studies.robustness import (
    CRITERIA,
    CRITERIA_BY_KEY,
    LAWS,
    run_benchmark,
    with_law,
    write_outputs,
)

#: [s] a run must be longer than this: the swing-up, then some balance.
MIN_DURATION = 6.0


def main(argv: list[str] | None = None) -> int:
    parser = LabArgumentParser(description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--output', type=Path, default=Path('out/robustness'))
    parser.add_argument('--criteria', default=','.join(c.key for c in CRITERIA),
                        help='comma-separated criteria (default: all)')
    parser.add_argument('--laws', default=','.join(LAWS), help='comma-separated laws')
    parser.add_argument('--law', metavar='SPEC',
                        help='one more balance law, by the name or spec the controller takes '
                        'as its integrator mode (a line of its own in every table and plot)')
    parser.add_argument('--runs', type=int, default=4, help='ensemble size per condition')
    parser.add_argument('--duration', type=float, default=20.0, help='simulated s per run')
    add_pool_options(parser)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    for option, text, known in (('--criteria', args.criteria, CRITERIA_BY_KEY),
                                ('--laws', args.laws, LAWS)):
        unknown = [k for k in text.split(',') if k not in known]
        if unknown:
            refuse(parser, option, text, f"unknown {unknown[0]!r}; known: {', '.join(known)}")
    criteria = tuple(CRITERIA_BY_KEY[k] for k in args.criteria.split(','))
    laws = tuple(args.laws.split(','))
    check_law(parser, '--law', args.law)
    settings = LAWS
    if args.law is not None:
        key, settings = with_law(args.law)
        laws += (key,)
    check_range(parser, '--runs', args.runs, 1)
    check_range(parser, '--duration', args.duration, MIN_DURATION, unit='s (swing-up and '
                'balance)', above=True)
    check_output(parser, '--output', args.output)
    start = time.monotonic()

    def progress(done: int, total: int) -> None:
        print(f'\r{done}/{total} runs, {time.monotonic() - start:.0f} s', end='',
              flush=True)

    with lab_executor(args.workers, args.dask_scheduler) as executor:
        results = run_benchmark(criteria, laws, args.runs, args.duration, executor, progress,
                                settings)
    print()
    for path in write_outputs(results, args.output):
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
