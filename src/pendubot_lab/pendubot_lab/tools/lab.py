"""lab: the lab course's tool (docs/course/README.md).

    lab list                                       the exercises
    lab target --student ID                        the student's balance target
    lab rig --student ID [start_graph options]     the graph on the student's own rig
    lab rig --student ID --excite KIND [...]       the same, the arm excited (identify)
    lab check EXERCISE SUBMISSION --student ID [--output DIR]
    lab grade EXERCISE --roster CSV --submissions DIR [--output DIR]
              [--workers N | --dask-scheduler ADDR]

``check`` writes report.md, report.json and figure.png; its exit status is 0 for a pass, 1
for a fail (the failing criteria and their measured values are printed), 2 for a
submission that does not load (the reason is printed). ``grade`` writes grades.csv. The
course secret is --course-secret, else $PENDUBOT_COURSE_SECRET, else the demo secret.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys

from pendubot_lab.cli.option_refusals import LabArgumentParser
from pendubot_lab.course.excitation import KINDS, host_command
from pendubot_lab.course.exercises import EXERCISES
from pendubot_lab.course.roster import EXIT, TIME_LIMIT, Job, check_limited, grade, read_roster
from pendubot_lab.course.student_rig import (
    SECRET_ENV,
    StudentRig,
    course_secret,
    rig_loop_config,
    student_rig,
)
from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_msgs_py.names import CONTROLLER_NODE
from pendubot_sim.hidden_rig import HIDDEN_RIG_ENV, encode

#: Ensemble runs per check.
RUNS = 8


def _add_student(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--student', required=True, metavar='ID',
                        help='student id: letters, digits, "-", "_" and "."')
    _add_secret(parser)


def _add_secret(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--course-secret', default=None, metavar='SECRET',
                        help=f'the course secret (default: ${SECRET_ENV}, else the demo '
                        'secret)')


def build_parser() -> argparse.ArgumentParser:
    parser = LabArgumentParser(prog='lab', description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest='verb', required=True, metavar='VERB')
    verbs.add_parser('list', help='the exercises')
    _add_student(verbs.add_parser('target', help="the student's balance target"))
    rig = verbs.add_parser('rig', help="start the graph on the student's own rig; any other "
                           "option is start_graph's (scripts/start_graph.py --help)")
    _add_student(rig)
    rig.add_argument('--excite', choices=list(KINDS), default=None, metavar='KIND',
                     help=f"excite the hanging arm ({', '.join(KINDS)}) instead of the "
                     "lab's controller, e.g. with --record DIR (docs/course/identify.md)")
    exercises = list(EXERCISES)
    check = verbs.add_parser('check', help='check one submission')
    check.add_argument('exercise', choices=exercises, metavar='EXERCISE',
                       help=f"one of {', '.join(exercises)}")
    check.add_argument('submission', type=Path, metavar='SUBMISSION')
    _add_student(check)
    check.add_argument('--output', type=Path, default=Path('lab-check'), metavar='DIR',
                       help='folder of report.md, report.json and figure.png')
    check.add_argument('--runs', type=int, default=RUNS, help='ensemble runs')
    check.add_argument('--time-limit', type=float, default=TIME_LIMIT,
                       help='stop the check after this long [s]')
    grade_parser = verbs.add_parser('grade', help='check every submission of a roster')
    grade_parser.add_argument('exercise', choices=exercises, metavar='EXERCISE',
                              help=f"one of {', '.join(exercises)}")
    grade_parser.add_argument('--roster', type=Path, required=True, metavar='CSV')
    grade_parser.add_argument('--submissions', type=Path, required=True, metavar='DIR')
    grade_parser.add_argument('--output', type=Path, default=Path('lab-grades'),
                              metavar='DIR', help='folder of grades.csv and the reports')
    grade_parser.add_argument('--runs', type=int, default=RUNS, help='ensemble runs')
    grade_parser.add_argument('--time-limit', type=float, default=TIME_LIMIT,
                              help='stop a check after this long [s]')
    where = grade_parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=1, help='checks at a time')
    where.add_argument('--dask-scheduler', default=None, metavar='ADDR',
                       help='run the checks on this Dask scheduler (tcp://host:8786)')
    _add_secret(grade_parser)
    return parser


def _rig(parser: argparse.ArgumentParser, args: argparse.Namespace) -> StudentRig:
    try:
        secret = course_secret(args.course_secret, os.environ)
        return student_rig(args.student, secret)
    except ValueError as err:
        parser.error(str(err))
        raise


def hidden_environment(rig: StudentRig) -> str:
    """The value of the sim's hidden-settings variable for ``rig``."""
    config = rig_loop_config(rig, LoopConfig())
    return encode(rig.rig_settings(), config.encoder_zero_offset)


def run_rig(rig: StudentRig, start_args: list[str], excite: str | None = None) -> int:
    """The starter on ``rig``: its hidden settings to the sim in its environment, the
    student's target, the model's gains and the energy swing-up (unless ``--swing-up``
    names another) to the controller; or, with
    ``excite``, that excitation (`excitation.KINDS`) in place of the lab's controller."""
    from pendubot_lab.tools import start_graph

    options, ros_args = start_args, []
    if '--' in start_args:
        i = start_args.index('--')
        options, ros_args = start_args[:i], start_args[i + 1:]
    controller = ['-p', f'{CONTROLLER_NODE}:target_q1:={rig.target_q1!r}',
                  '-p', f'{CONTROLLER_NODE}:gain_source:=model']
    if not any(o == '--swing-up' or o.startswith('--swing-up=') for o in options):
        controller += ['-p', f'{CONTROLLER_NODE}:swing_up_method:=energy']
    if excite is not None:
        options, controller = [*options, '--controller-command', host_command(excite)], []
    print(f'student {rig.student}: your target is q1 = {rig.target_q1:.4f} rad '
          f'({math.degrees(rig.target_q1):.2f} deg), link 2 upright', flush=True)
    os.environ[HIDDEN_RIG_ENV] = hidden_environment(rig)
    try:
        return start_graph.main([*options, '--', *controller, *ros_args])
    finally:
        os.environ.pop(HIDDEN_RIG_ENV, None)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    if argv[:1] == ['rig']:  # the rest is start_graph's
        known, rest = parser.parse_known_args(argv)
        return run_rig(_rig(parser, known), rest, known.excite)
    args = parser.parse_args(argv)
    if args.verb == 'list':
        for e in EXERCISES.values():
            print(f'{e.id:12s} {e.title}\n{"":12s} submission: {e.submission}; handout: '
                  f'{e.handout}')
        return 0
    if args.verb == 'target':
        rig = _rig(parser, args)
        print(f'{rig.target_q1:.6f} rad ({math.degrees(rig.target_q1):.3f} deg)')
        return 0
    if args.runs < 1:
        parser.error(f'--runs {args.runs}: at least 1')
    if not args.time_limit > 0:
        parser.error(f'--time-limit {args.time_limit}: must be > 0 s')
    secret = course_secret(args.course_secret, os.environ)
    if args.verb == 'check':
        rig = _rig(parser, args)
        outcome = check_limited(Job(args.exercise, str(args.submission), rig.student, secret,
                                    args.runs, str(args.output)), args.time_limit)
        if outcome['summary']:
            print(outcome['summary'])
            print(f"report: {args.output / 'report.md'}")
        else:
            print(f"{args.exercise} for {rig.student}: {outcome['status'].upper()}: "
                  f"{outcome['reason']}", file=sys.stderr)
        return EXIT[outcome['status']]
    if args.workers < 1:
        parser.error(f'--workers {args.workers}: at least 1')
    try:
        rows = read_roster(args.roster, args.submissions)
    except ValueError as err:
        parser.error(str(err))
    table = grade(args.exercise, rows, secret, args.output, args.runs, args.workers,
                  args.dask_scheduler, args.time_limit)
    counts = {g: sum(r['grade'] == g for r in table) for g in ('pass', 'fail', 'error',
                                                               'refused')}
    print(f"graded {len(table)} rows: {', '.join(f'{v} {k}' for k, v in counts.items())}; "
          f"{args.output / 'grades.csv'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
