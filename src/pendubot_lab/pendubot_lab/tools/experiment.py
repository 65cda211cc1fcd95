"""Reproduce the thesis experiment (figures 4.3-4.5) from the running graph.

Runs the five cases of the thesis, each as an ensemble of --runs runs from hanging (run 0
unperturbed, the others with the start and the encoders' zero moved within one count).
Every run goes through the in-process loop; the first --graph-runs of each case (default
1: run 0, the thesis run) also run on the lockstep graph, on a ROS domain of their own
(localhost only), recorded (bag + CSV), and each must equal its in-process twin digest for
digest, else the experiment fails. Writes fig_4_3.png, fig_4_4.png, fig_4_5.png (median
run, p5-p95 band; the caption says which runs came from the graph; each only when every case
it draws was run), metrics.md and metrics.json (median, p5, p95, min, max and every run's
value) to --output, and when done says what it wrote there, which figures and why not the
others, and which files of earlier runs in --output it left as they were.

    scripts/experiment.py                         # 16 x 60 s per case, run 0 on the graph
    scripts/experiment.py --graph-runs all        # every run on the graph (slow)
    scripts/experiment.py --in-process            # no graph run (--graph-runs 0)
    scripts/experiment.py --runs 1                # the thesis run alone
    scripts/experiment.py --duration 10 --output out/quick
    scripts/experiment.py --replot                # figures + metrics from the saved runs
    scripts/experiment.py --law conditional --in-process   # one more case: a law by name
    scripts/experiment.py --sweep mu=0.05,0.1,0.15,0.25,0.5 --in-process
    scripts/experiment.py --sweep disturbance=-2,-1.6,-1,0     # run 0 of each on the graph
    scripts/experiment.py --sweep counts=1250,5000,20000 --base conditional_mu0.15
    scripts/experiment.py --in-process --dask-scheduler tcp://10.0.0.5:8786  # a cluster
    scripts/experiment.py --in-process --plant coulomb=0.15,0 --plant delay_samples=1 \
        --controller gain_source=model --controller target_q1=1.9199   # another rig

In-process runs go to a local process pool over the machine's cores (--workers), or to a
Dask distributed cluster (--dask-scheduler); the results are the same bits either way.

    scripts/experiment.py --controller-command '.venv/bin/python my_controller.py' --runs 4

--controller-command runs the experiment with a program of one's own in place of the lab's
controller (any executable, see start_graph): the two cases that reach it, own (no
disturbance) and own_dist (d = -1.6 V, passed to it as -p disturbance_voltage:=-1.6, which
it must declare), every run on the lockstep graph (no in-process twin exists for it);
figures fig_own_q1.png, fig_own_q2.png (pendubot_lab.studies.experiment_command).
A bad option value (a sweep value, a --plant or --controller setting the node would refuse,
an unknown case) or an --output that cannot be written is refused before anything starts:
one line naming it and what is valid, exit status 2.
"""

from __future__ import annotations

import argparse
from concurrent.futures import Executor
from pathlib import Path
import shlex
import sys
import time

from pendubot_lab.cli.option_refusals import (
    LabArgumentParser,
    check_command,
    check_output,
    check_range,
    refuse,
    shown,
)
from pendubot_lab.cli.parameter_checks import check_law, check_node_values, node_spec, spec_refusal
from pendubot_lab.cli.shared_options import add_pool_options
from pendubot_lab.loop.ensemble import lab_executor
from pendubot_lab.loop.overrides import (
    CONTROLLER_DEFAULTS,
    PLANT_DEFAULTS,
    Overrides,
    parse_settings,
)
from pendubot_lab.studies.experiment import (
    FIGURES,
    SWEEP_BASE,
    THESIS_CASES,
    law_case,
    parse_sweep,
)
from pendubot_lab.studies.experiment_command import (
    COMMAND_CASES,
    command_cases,
    run_command_experiment,
)
from pendubot_lab.studies.experiment_runs import run_experiment, run_sweep, sweep_cases
from pendubot_lab.studies.output_folder import (
    Snapshot,
    case_of,
    figures_not_drawn,
    report_lines,
    saved_cases,
)
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

#: The node parameter each sweepable setting (experiment.SWEEPABLE) becomes on the graph
#: (graph_config.node_parameters): a swept value must be one the node takes.
SWEPT_PARAMETERS = {'mu': (CONTROLLER_NODE, 'mu'),
                    'gamma': (CONTROLLER_NODE, 'law.gamma'),
                    'disturbance': (CONTROLLER_NODE, 'disturbance_voltage'),
                    'rate': (SIM_NODE, 'rate_hz'),
                    'counts': (SIM_NODE, 'encoder_counts_per_rev'),
                    'epsilon': (OBSERVER_NODE, 'epsilon')}


def graph_runs_value(text: str) -> int | str:
    """``--graph-runs``: a count >= 0 or ``all``."""
    if text == 'all':
        return text
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a count >= 0 or 'all'")
    return value


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = LabArgumentParser(description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--output', type=Path, default=Path('out/experiment'),
                        help='output folder (default out/experiment)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated seconds per case (default 60)')
    parser.add_argument('--graph-runs', type=graph_runs_value, default=1, metavar='N|all',
                        help='ensemble members of each case (or sweep value) that also run '
                        'on the graph, checked against their in-process twins (default 1: '
                        'run 0)')
    parser.add_argument('--in-process', action='store_const', const=0, dest='graph_runs',
                        help='run nothing on the graph (--graph-runs 0)')
    parser.add_argument('--cases', default=','.join(c.key for c in THESIS_CASES),
                        help='comma-separated case keys (default: all five)')
    parser.add_argument('--law', metavar='SPEC',
                        help='one more case beside the thesis cases: this balance law (the '
                        'name the controller takes as its integrator mode) under the thesis '
                        'disturbance, drawn in every figure (key law_<SPEC>)')
    parser.add_argument('--sweep', metavar='NAME=V1,V2,...',
                        help='sweep mu, disturbance, rate, counts (encoder counts/rev) or '
                        'epsilon (observer) of the base case')
    parser.add_argument('--base', default=SWEEP_BASE.key,
                        help=f'case a sweep varies (default {SWEEP_BASE.key})')
    parser.add_argument('--runs', type=int, default=16,
                        help='ensemble size per case or sweep value; 1 = the unperturbed '
                        'run alone (default 16)')
    add_pool_options(parser)
    parser.add_argument('--plant', action='append', metavar='NAME=VALUE',
                        help='a rig setting of every case, by its sim parameter name, e.g. '
                        'coulomb=0.15,0 viscous=0.02,0 th_scale=1.1,1,1,0.9,1 delay_samples=1 '
                        '(repeatable; see docs/plant-effects.md)')
    parser.add_argument('--controller', action='append', metavar='NAME=VALUE',
                        help='a controller parameter of every case, e.g. target_q1=1.9199 '
                        'gain_source=model disturbance_in_swing_up=true (repeatable)')
    parser.add_argument('--controller-command', metavar="'CMD ...'",
                        help="run the cases on the graph with this program in place of the lab's "
                        'controller (cases own, own_dist; no in-process twin)')
    parser.add_argument('--replot', action='store_true',
                        help='run nothing: redraw figures and metrics from the runs saved '
                        'in --output')
    args = parser.parse_args(argv)
    check_options(parser, args)
    return args


def check_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse a bad value before anything starts (one line, exit status 2); sets
    ``args.overrides`` (the --plant and --controller settings) and ``args.swept`` (the
    sweep's name and values, or None)."""
    check_output(parser, '--output', args.output)
    args.command = None
    if args.controller_command is not None:
        args.command = check_command(parser, '--controller-command', args.controller_command)
        check_own_controller_options(parser, args)
    check_range(parser, '--duration', args.duration, 0.0, unit='s', above=True)
    check_range(parser, '--runs', args.runs, 1)
    if args.law is not None and args.sweep:
        refuse(parser, '--law', args.law, 'not with --sweep (a sweep varies --base)')
    keys = [c.key for c in (THESIS_CASES if args.command is None else COMMAND_CASES)]
    unknown = [k for k in args.cases.split(',') if k not in keys]
    if unknown:
        refuse(parser, '--cases', args.cases, f"unknown case {unknown[0]!r}; the cases are "
               f"{', '.join(keys)}")
    if args.base not in [c.key for c in THESIS_CASES]:
        refuse(parser, '--base', args.base, 'unknown case; the cases are '
               f"{', '.join(c.key for c in THESIS_CASES)}")
    settings: dict[str, dict[str, object]] = {}
    for option, items, defaults, node, what in (
            ('--plant', args.plant, PLANT_DEFAULTS, SIM_NODE, 'plant'),
            ('--controller', args.controller, CONTROLLER_DEFAULTS, CONTROLLER_NODE,
             'controller')):
        settings[node] = {}
        for item in items or ():
            try:
                ((name, value),) = parse_settings([item], defaults, what)
            except ValueError as err:
                refuse(parser, option, item, str(err))
            why = spec_refusal(node_spec(node, name), value)
            if why:
                refuse(parser, option, item, why)
            settings[node][name] = value
        if items:
            check_node_values(parser, f"{option} {' '.join(items)}", node, settings[node])
    prefix = 'law.'  # the --controller law.<name>=VALUE settings reach the --law law
    check_law(parser, '--law', args.law, {name[len(prefix):]: value for name, value
                                          in settings[CONTROLLER_NODE].items()
                                          if name.startswith(prefix)})
    try:
        args.overrides = Overrides.parse(args.plant, args.controller)
    except ValueError as err:
        parser.error(f'--plant/--controller: {err}')
    args.swept = None
    if args.sweep:
        try:
            name, values = parse_sweep(args.sweep)
        except ValueError as err:
            refuse(parser, '--sweep', args.sweep, str(err))
        for value in values:
            why = spec_refusal(node_spec(*SWEPT_PARAMETERS[name]), value)
            if why:
                refuse(parser, '--sweep', args.sweep, f'{name} {shown(value)}: {why}')
        args.swept = name, values


def check_own_controller_options(parser: argparse.ArgumentParser,
                                 args: argparse.Namespace) -> None:
    """With --controller-command: refuse what only the lab's controller or the in-process
    loop has; the thesis's cases become `COMMAND_CASES`."""
    for option, given in (('--sweep', args.sweep), ('--controller', args.controller),
                          ('--dask-scheduler', args.dask_scheduler),
                          ('--workers', args.workers)):
        if given:
            refuse(parser, option, ' '.join(given) if isinstance(given, list) else given,
                   'not with --controller-command (the lab controller and in-process runs '
                   'only)')
    if args.graph_runs == 0:
        parser.error('--in-process/--graph-runs 0: a --controller-command runs on the graph '
                     'only (no in-process twin exists for it)')
    if args.cases == ','.join(c.key for c in THESIS_CASES):
        args.cases = ','.join(c.key for c in COMMAND_CASES)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    start = time.monotonic()
    with lab_executor(args.workers, args.dask_scheduler) as executor:
        status = run(args, executor)
    print(f'done in {time.monotonic() - start:.0f} s', flush=True)
    return status


def run(args: argparse.Namespace, executor: Executor) -> int:
    """Run what the (checked) options ask for; say what it wrote to ``--output``."""
    overrides = args.overrides
    before = Snapshot.take(args.output)
    if args.command is not None:
        cases = [overrides.on_case(c) for c in command_cases(args.cases.split(','))]
        try:
            run_command_experiment(args.command, args.output, args.duration, cases,
                                   runs=args.runs, reuse=args.replot)
        except RuntimeError as err:  # the program failed or does not take the disturbance
            print(f'\nexperiment: error: {err}', file=sys.stderr, flush=True)
            return 1
        say_written(args, before, [c.key for c in cases], {})
        print(f'every run on the lockstep graph with {shlex.join(args.command)} (no '
              'in-process twin)', flush=True)
        print((args.output / 'metrics.md').read_text().split('## Definitions')[0])
    elif args.swept:
        name, values = args.swept
        base = overrides.on_case({c.key: c for c in THESIS_CASES}[args.base])
        results = run_sweep(name, values, args.output, args.duration, args.graph_runs,
                            base=base, runs=args.runs, executor=executor)
        print(f'sweep of {name} over {len(results)} values', flush=True)
        say_written(args, before, [c.key for c in sweep_cases(base, name, values)], {})
    else:
        wanted = args.cases.split(',')
        cases = [overrides.on_case(c) for c in THESIS_CASES if c.key in wanted]
        if args.law is not None:
            cases.append(overrides.on_case(law_case(args.law)))
        run_experiment(args.output, args.duration, args.graph_runs, cases, runs=args.runs,
                       reuse=args.replot, executor=executor)
        keys = [c.key for c in cases]
        say_written(args, before, keys, figures_not_drawn(FIGURES, keys))
        print((args.output / 'metrics.md').read_text().split('## Definitions')[0])
    return 0


def say_written(args: argparse.Namespace, before: Snapshot, keys: list[str],
                missing: dict[str, list[str]]) -> None:
    """Print what the run wrote to ``--output`` (per case of ``keys``, the figures, and
    the figures of ``missing`` not drawn and why) and what was there before that it left
    as it was; with ``--replot`` the saved runs it read are no such leftover."""
    changes = before.changes()
    known = [*keys, *saved_cases(changes.left)]  # linear_dist's files are not linear's
    inputs = [n for n in changes.left if case_of(n, known) in keys] if args.replot else []
    for line in report_lines(args.output, changes, keys, missing, inputs):
        print(line, flush=True)


if __name__ == '__main__':
    sys.exit(main())
