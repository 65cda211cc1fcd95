"""The ``conditional`` exercise: one's own conditional integrator (thesis eqs. 2.8-2.9).

The submission is a balance law (`law_submission`) that declares the parameter ``mu`` (and
may declare ``gamma``) and uses nothing of ``pendubot_controller.laws`` (the built-in
conditional law and its integrator). The check has two parts:

1. On the nominal rig, in the thesis's conditional case (thesis gains at 75 deg, the
   thesis swing-up, -1.6 V, mu = 0.25, gamma = 1; the law's other parameters at their
   defaults), it runs beside the built-in ``conditional`` law on the same ensemble members
   for `FOLLOW_DURATION` s. The deviation of a run is the RMS of its q1 minus the built-in
   run's q1 after the catch [deg]. The tolerance comes from the built-in law's own spread:
   the 95th percentile, over every pair of its runs, of the same RMS between them (two
   runs that differ only within an encoder count at the start). The median deviation
   must be within it.
2. On the student's rig at the student's target, with the energy swing-up, -1.6 V and the
   submission's parameter values, beside the student's linear law (the lab's ``none``): it
   balances `HOLD` s in at least 90 % of the runs, with the median |e_ss| at most
   `E_SS_RATIO` of the linear law's.
"""

from __future__ import annotations

from dataclasses import replace
from itertools import combinations
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from pendubot_controller.law_api import law_parameters
from pendubot_controller.law_registry import load_object
from pendubot_lab.course.balance_exercise import balanced_criterion
from pendubot_lab.course.grading import CheckOptions, CheckResult, Criterion, Exercise, Spread
from pendubot_lab.course.law_submission import (
    LawSubmission,
    abs_spread,
    fault_notes,
    handover_notes,
    load_law,
    rig_settings,
    run_law,
)
from pendubot_lab.course.report import trace_figure
from pendubot_lab.course.student_rig import StudentRig, rig_loop_config
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import lab_executor, map_runs
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE

#: The thesis's case the law must follow (mu = 0.25, -1.6 V).
FOLLOW_CASE = next(c for c in THESIS_CASES if c.key == 'conditional_mu0.25')
#: [s] the length of the runs of part 1.
FOLLOW_DURATION = 20.0
#: The parameters part 1 sets.
FOLLOW_PARAMETERS = {'mu': 0.25, 'gamma': 1.0}
#: [s] the window after the catch in part 2.
HOLD = 20.0
#: The median |e_ss| must be at most this share of the linear law's.
E_SS_RATIO = 0.1
#: The module whose objects an own integrator may not use.
BUILT_IN = 'pendubot_controller.laws'


def uses_built_in(spec: str) -> list[str]:
    """The objects of `BUILT_IN` that the law's file or class holds or derives from."""
    cls = load_object(spec)
    module = sys.modules.get(getattr(cls, '__module__', ''), None)
    found = set()
    for name, obj in (vars(module).items() if module is not None else ()):
        if getattr(obj, '__module__', None) == BUILT_IN or getattr(obj, '__name__', '') \
                == BUILT_IN:
            found.add(name)
    for base in getattr(cls, '__mro__', ()):
        if base.__module__ == BUILT_IN:
            found.add(base.__name__)
    return sorted(found)


def q1_run(config: LoopConfig) -> tuple[np.ndarray, float | None]:
    """(q1 (N,) [rad], catch [s] or None) of one run; on any worker."""
    traj = simulate(config)
    return traj.x[:, 0].copy(), traj.catch_time()


def follow(law: LawSubmission, options: CheckOptions) -> tuple[Spread, float, list[Any]]:
    """Part 1: (the deviations' spread [deg], the tolerance [deg], the traces)."""
    duration = options.duration or FOLLOW_DURATION
    built_in = replace(FOLLOW_CASE, mode='conditional')
    own = replace(FOLLOW_CASE, mode=law.spec)
    declared = {p.name for p in law_parameters(law.spec)}
    own_params = tuple((k, v) for k, v in FOLLOW_PARAMETERS.items() if k in declared)
    configs = []
    for case in (built_in, own):
        for i in range(options.runs):
            config = replace(case, run=i).loop_config(duration)
            if case is own:  # the law's defaults but mu (and gamma)
                config = replace(config, supervisor=replace(config.supervisor,
                                                            law_params=own_params))
            configs.append(config)
    if options.workers <= 1:
        results = map_runs(q1_run, configs)
    else:
        with lab_executor(options.workers) as pool:
            results = map_runs(q1_run, configs, pool)
    ref, mine = results[:options.runs], results[options.runs:]
    rate = FOLLOW_CASE.rate

    def rms(a: tuple[np.ndarray, float | None], b: tuple[np.ndarray, float | None]) -> float:
        catches = [c for c in (a[1], b[1]) if c is not None]
        if len(catches) < 2:
            return math.inf
        start = int(round(max(catches) * rate))
        return math.degrees(float(np.sqrt(np.mean((a[0][start:] - b[0][start:]) ** 2))))

    spread = [rms(a, b) for a, b in combinations(ref, 2)]
    tolerance = float(np.percentile(spread, 95.0)) if spread else 0.0
    t = np.arange(len(ref[0][0])) / rate
    traces = [('built-in', [(t[::25], np.degrees(q[::25] - FOLLOW_CASE.target()[0]))
                            for q, _ in ref]),
              ('your law', [(t[::25], np.degrees(q[::25] - FOLLOW_CASE.target()[0]))
                            for q, _ in mine])]
    return Spread.of([rms(a, b) for a, b in zip(mine, ref, strict=True)]), tolerance, traces


def check(submission: Path, rig: StudentRig, options: CheckOptions) -> CheckResult:
    """Grade the law at ``submission`` on ``rig`` (SubmissionError if it does not load)."""
    law = load_law(submission, exercise_sets=(), required=('mu',))
    built = uses_built_in(law.spec)
    own = Criterion('own integrator', float(not built), 1.0, '', not built,
                    f'uses nothing of {BUILT_IN}'
                    + (f' (it uses {", ".join(built)})' if built else ''))
    if built:
        return CheckResult('conditional', rig.student, [own], None,
                           [f'write the integrator yourself: the law uses {built}'])
    deviation, tolerance, traces = follow(law, options)
    base = rig_loop_config(rig, LoopConfig())
    runs = run_law(base, rig_settings(law.spec, law.law_params(), rig.target_q1,
                                      THESIS_DISTURBANCE), HOLD, options)
    linear = run_law(base, rig_settings('none', (), rig.target_q1, THESIS_DISTURBANCE), HOLD,
                     options)
    e_ss = abs_spread([r.e_ss_deg for r in runs])
    linear_e_ss = abs_spread([r.e_ss_deg for r in linear])
    limit = E_SS_RATIO * linear_e_ss.median
    criteria = [
        own,
        Criterion('follows the built-in law', deviation, tolerance, 'deg',
                  deviation.median <= tolerance,
                  'median RMS of q1 minus the built-in run on the nominal rig (mu = 0.25, '
                  f"d = {THESIS_DISTURBANCE:g} V) within the built-in runs' own spread "
                  '(p95 over pairs)'),
        balanced_criterion(runs, HOLD),
        Criterion('e_ss', e_ss, limit, 'deg', e_ss.runs > 0 and e_ss.median <= limit,
                  f'on your rig, d = {THESIS_DISTURBANCE:g} V: median |q1 error| at most '
                  f"{E_SS_RATIO:g} of your linear law's ({linear_e_ss.text()})"),
    ]

    def figure(path: Path) -> None:
        trace_figure(path, traces, 'conditional, nominal rig: q1 - 75 deg, your law and the '
                     f'built-in, d = {THESIS_DISTURBANCE:g} V')

    notes = [f'your target: q1 = {rig.target_q1:.4f} rad, link 2 upright',
             *handover_notes(runs), *fault_notes(runs)]
    return CheckResult('conditional', rig.student, criteria, figure, notes)


EXERCISE = Exercise(
    'conditional', 'your own conditional integrator (thesis eqs. 2.8-2.9)',
    'a balance law declaring mu: law.py[:Class], or a YAML of law: and parameters:',
    'docs/course/conditional.md', check)
