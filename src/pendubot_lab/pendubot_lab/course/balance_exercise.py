"""The ``balance`` exercise: place the poles for one's own target, on the identified model.

The submission is a balance law (`law_submission`). The check runs it on the student's rig
at the student's target q1 (`StudentRig.target_q1`, 60-100 deg; link 2 upright), with the
lab's energy swing-up and no disturbance, as an ensemble of ``options.runs`` runs, each
`law_submission.CATCH_DEADLINE` + `HOLD` s. It passes when

- in at least `BALANCED_SHARE` of the runs in which the energy swing-up caught the arm
  within the deadline and its capture handed it to the law, the law then kept it balanced
  for `HOLD` s (runs the lab's swing-up never handed over do not count; the report says
  how many), and
- the median over those runs of |e_ss|, the mean q1 error on the encoders over the last
  5 s of the `HOLD` s, is under `E_SS_LIMIT_DEG` (an encoder count is 0.29 deg).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pendubot_lab.course.grading import CheckOptions, CheckResult, Criterion, Exercise
from pendubot_lab.course.law_submission import (
    RunMeasure,
    abs_spread,
    balanced_fraction,
    fault_notes,
    handover_notes,
    load_law,
    rig_settings,
    run_law,
)
from pendubot_lab.course.report import trace_figure
from pendubot_lab.course.student_rig import StudentRig, rig_loop_config
from pendubot_lab.loop.closed_loop import LoopConfig

#: [s] the law must hold the arm this long after the catch.
HOLD = 20.0
#: The share of the runs that must balance.
BALANCED_SHARE = 0.9
#: [deg] the median |e_ss| must be under this.
E_SS_LIMIT_DEG = 0.6


def balanced_criterion(runs: Sequence[RunMeasure], hold: float = HOLD) -> Criterion:
    """The criterion 'balanced': the share of the runs handed over to the law that it held
    ``hold`` s (`law_submission.balanced_fraction`)."""
    share = balanced_fraction(runs)
    handed = sum(r.handed_over for r in runs)
    held = sum(r.balanced for r in runs)
    return Criterion('balanced', share, BALANCED_SHARE, 'share of runs',
                     handed > 0 and share >= BALANCED_SHARE - 1e-12,
                     f'of the runs the energy swing-up handed to the law, at least '
                     f'{BALANCED_SHARE:.0%} balanced {hold:g} s ({held} of {handed})')


def check(submission: Path, rig: StudentRig, options: CheckOptions) -> CheckResult:
    """Grade the law at ``submission`` on ``rig`` (SubmissionError if it does not load)."""
    law = load_law(submission)
    runs = run_law(rig_loop_config(rig, LoopConfig()),
                   rig_settings(law.spec, law.law_params(), rig.target_q1, 0.0), HOLD,
                   options)
    e_ss = abs_spread([r.e_ss_deg for r in runs])
    criteria = [
        balanced_criterion(runs),
        Criterion('e_ss', e_ss, E_SS_LIMIT_DEG, 'deg', e_ss.runs > 0 and
                  e_ss.median < E_SS_LIMIT_DEG,
                  f'median |q1 error| on the encoders over the last 5 s of the {HOLD:g} s '
                  f'under {E_SS_LIMIT_DEG:g} deg'),
    ]

    def figure(path: Path) -> None:
        trace_figure(path, [('your law', [(r.t, r.q1_deg) for r in runs])],
                     f'balance, {rig.student}: q1 - your target, {len(runs)} runs',
                     [(E_SS_LIMIT_DEG, f'+-{E_SS_LIMIT_DEG:g} deg')])

    notes = [f'your target: q1 = {rig.target_q1:.4f} rad, link 2 upright',
             *handover_notes(runs), *fault_notes(runs)]
    return CheckResult('balance', rig.student, criteria, figure, notes)


EXERCISE = Exercise(
    'balance', 'place the poles for your own target, on your identified model',
    'a balance law: law.py[:Class], or a YAML of law: and parameters:',
    'docs/course/balance.md', check)
