"""The ``integral`` exercise: reject the thesis's -1.6 V with integral action.

The submission is a balance law (`law_submission`). The check runs it, and beside it the
student's linear law (the lab's linear state feedback ``none``, designed from the model
for the student's target), on the student's rig at the student's target with the energy
swing-up and `DISTURBANCE` added in balance, on the same ensemble members. It passes when

- in at least 90 % of the runs the law kept the arm balanced for `HOLD` s
  after the catch;
- the median |e_ss| (mean q1 error on the encoders over the window's last `E_SS_WINDOW`
  s) is under `E_SS_LIMIT_DEG`. On a rig with Coulomb friction integral action hunts: the
  arm stick-slips about the target (a few degrees, about a second a cycle), so e_ss is the
  mean over many cycles, the window's last 15 s (5 s would leave a part-cycle's few
  hundredths of a degree, the threshold's size);
- the median IAE of q1 over the window is below the linear law's median IAE.
"""

from __future__ import annotations

from pathlib import Path

from pendubot_lab.course.balance_exercise import balanced_criterion
from pendubot_lab.course.grading import CheckOptions, CheckResult, Criterion, Exercise, Spread
from pendubot_lab.course.law_submission import (
    abs_spread,
    fault_notes,
    handover_notes,
    load_law,
    rig_settings,
    run_law,
)
from pendubot_lab.course.report import trace_figure
from pendubot_lab.course.student_rig import StudentRig, rig_loop_config
from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE

#: [V] the disturbance added to the law's output in balance (the thesis's).
DISTURBANCE = THESIS_DISTURBANCE
#: [s] the window after the catch.
HOLD = 20.0
#: [s] e_ss is the mean q1 error over the window's last this many seconds.
E_SS_WINDOW = 15.0
#: [deg] the median |e_ss| must be under this.
E_SS_LIMIT_DEG = 0.05
#: The linear law the IAE is compared with.
LINEAR_LAW = 'none'


def check(submission: Path, rig: StudentRig, options: CheckOptions) -> CheckResult:
    """Grade the law at ``submission`` on ``rig`` (SubmissionError if it does not load)."""
    law = load_law(submission)
    base = rig_loop_config(rig, LoopConfig())
    runs = run_law(base, rig_settings(law.spec, law.law_params(), rig.target_q1, DISTURBANCE),
                   HOLD, options, E_SS_WINDOW)
    linear = run_law(base, rig_settings(LINEAR_LAW, (), rig.target_q1, DISTURBANCE), HOLD,
                     options, E_SS_WINDOW)
    e_ss = abs_spread([r.e_ss_deg for r in runs])
    iae = Spread.of([r.iae_rad_s for r in runs if r.iae_rad_s is not None])
    linear_iae = Spread.of([r.iae_rad_s for r in linear if r.iae_rad_s is not None])
    criteria = [
        balanced_criterion(runs, HOLD),
        Criterion('e_ss', e_ss, E_SS_LIMIT_DEG, 'deg',
                  e_ss.runs > 0 and e_ss.median < E_SS_LIMIT_DEG,
                  f'median |q1 error| on the encoders over the last {E_SS_WINDOW:g} s of the '
                  f'{HOLD:g} s, d = {DISTURBANCE:g} V, under {E_SS_LIMIT_DEG:g} deg'),
        Criterion('iae', iae, linear_iae.median, 'rad s',
                  iae.runs > 0 and iae.median < linear_iae.median,
                  f'median integral of |q1 error| over the {HOLD:g} s below your linear '
                  f"law's ({linear_iae.text()})"),
    ]

    def figure(path: Path) -> None:
        trace_figure(path, [('your law', [(r.t, r.q1_deg) for r in runs]),
                            ('linear law', [(r.t, r.q1_deg) for r in linear])],
                     f'integral, {rig.student}: q1 - your target, d = {DISTURBANCE:g} V',
                     [(E_SS_LIMIT_DEG, f'+-{E_SS_LIMIT_DEG:g} deg')])

    notes = [f'your target: q1 = {rig.target_q1:.4f} rad, link 2 upright',
             *handover_notes(runs), *fault_notes(runs)]
    return CheckResult('integral', rig.student, criteria, figure, notes)


EXERCISE = Exercise(
    'integral', 'reject the -1.6 V disturbance with integral action',
    'a balance law: law.py[:Class], or a YAML of law: and parameters:',
    'docs/course/integral.md', check)
