"""Score a balance law beside the thesis laws (see --help).

--law SPEC names the law as the controller's integrator mode takes it (passed on
unchanged). It runs beside the thesis laws (linear, integral, conditional mu = 0.25 and
0.15), on the same ensemble seeds, in-process: the thesis experiment under the -1.6 V
disturbance (--runs runs of --duration s per law) and the robustness conditions
(--robustness-runs runs of --robustness-duration s per level of each of --criteria).
Writes scorecard.json, scorecard.md, scorecard_q1.png / scorecard_q2.png (figure 4.4's
style), scorecard_score.png and the robustness plots and tables (one line more) to
--output. The composite score and how to read it: docs/scorecard.md.

    scripts/scorecard.py --law conditional                    # 16 x 60 s, 4 x 20 s per level
    scripts/scorecard.py --law none --runs 4 --duration 30 --criteria delay,model
    scripts/scorecard.py --law integral --dask-scheduler tcp://10.0.0.5:8786   # a cluster

Runs go to a local process pool over the machine's cores (--workers) or to a Dask
distributed cluster (--dask-scheduler); the results are the same bits either way. A bad
option value (a law the controller does not take, a count or duration out of range) or an
--output that cannot be written is refused before anything starts: one line, status 2.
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
from pendubot_lab.studies.robustness import CRITERIA, CRITERIA_BY_KEY
from pendubot_lab.studies.scorecard import run_scorecard
from pendubot_lab.studies.scorecard_report import write_scorecard
from pendubot_lab.tools.robustness import MIN_DURATION


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = LabArgumentParser(description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--law', required=True, metavar='SPEC',
                        help='the balance law to score: the name the controller takes as its '
                        'integrator mode')
    parser.add_argument('--runs', type=int, default=16,
                        help='thesis-experiment runs per law (default 16)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated seconds per thesis-experiment run (default 60)')
    parser.add_argument('--robustness-runs', type=int, default=4,
                        help='runs per law and robustness level (default 4)')
    parser.add_argument('--robustness-duration', type=float, default=20.0,
                        help=f'simulated seconds per robustness run (default 20, more than '
                        f'{MIN_DURATION:g})')
    parser.add_argument('--criteria', default=','.join(c.key for c in CRITERIA),
                        help="comma-separated robustness criteria (default: all; 'none': no "
                        'robustness runs)')
    parser.add_argument('--output', type=Path, default=Path('out/scorecard'),
                        help='output folder (default out/scorecard)')
    add_pool_options(parser)
    args = parser.parse_args(argv)
    check_law(parser, '--law', args.law)
    check_range(parser, '--runs', args.runs, 1)
    check_range(parser, '--duration', args.duration, MIN_DURATION,
                unit='s (swing-up and balance)', above=True)
    check_range(parser, '--robustness-runs', args.robustness_runs, 1)
    check_range(parser, '--robustness-duration', args.robustness_duration, MIN_DURATION,
                unit='s (swing-up and balance)', above=True)
    keys = [] if args.criteria == 'none' else args.criteria.split(',')
    unknown = [k for k in keys if k not in CRITERIA_BY_KEY]
    if unknown:
        refuse(parser, '--criteria', args.criteria, f"unknown {unknown[0]!r}; known: "
               f"{', '.join(CRITERIA_BY_KEY)} (or none)")
    args.criteria = tuple(CRITERIA_BY_KEY[k] for k in keys)
    check_output(parser, '--output', args.output)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    start = time.monotonic()
    with lab_executor(args.workers, args.dask_scheduler) as executor:
        card = run_scorecard(args.law, args.duration, args.runs, args.robustness_runs,
                             args.robustness_duration, args.criteria, executor)
    for path in write_scorecard(card, args.output):
        print(f'wrote {path}')
    print((args.output / 'scorecard.md').read_text().split('\n## Thesis experiment')[0])
    print(f'done in {time.monotonic() - start:.0f} s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
