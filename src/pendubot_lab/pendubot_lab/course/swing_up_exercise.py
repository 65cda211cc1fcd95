"""The ``swing-up`` exercise: a swing-up of one's own, from hanging to the catch
(docs/course/swing-up.md).

The submission is a swing-up file (`pendubot_controller.swing_up_api`): ``swing_up.py``
with one `SwingUp` subclass, or ``swing_up.py:Class``. The check runs it as the
supervisor's ``swing_up_method`` on the student's rig (its th_i, friction, encoder zeros,
amplifier lag) with the conditional integrator, gains designed from the model for the
student's target q1 (`StudentRig.target_q1`), no disturbance, as an ensemble of
``options.runs`` runs (`ensemble.perturbed` members), each `CATCH_WITHIN` + `HOLD` s long
from hanging at rest. A run succeeds when a catch within `CATCH_WITHIN` s (the supervisor
enters balance: the swing-up's catch test said so) is followed by `HOLD` s of balance
without a fall; the exercise passes when at least `SHARE` of the runs succeed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from pendubot_controller.law_registry import LawSpecError, load_object
from pendubot_controller.supervisor import BALANCE, PHASES, Supervisor, SupervisorSettings
from pendubot_controller.swing_up_api import SwingUp, swing_up_class
from pendubot_lab.course.grading import (
    CheckOptions,
    CheckResult,
    Criterion,
    Exercise,
    Spread,
    SubmissionError,
)
from pendubot_lab.course.student_rig import StudentRig, rig_loop_config
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import lab_executor, map_runs, perturbed

#: [s] the catch must come within this of the start.
CATCH_WITHIN = 5.0
#: [s] and the arm must then stay balanced this long.
HOLD = 10.0
#: The share of the runs that must succeed.
SHARE = 0.9


def _one_class(path: Path) -> str:
    """'path:Class' for the one SwingUp subclass defined in the file ``path``."""
    module = str(load_object(f'{path}:__name__'))
    found = [name for name, obj in vars(sys.modules[module]).items()
             if isinstance(obj, type) and issubclass(obj, SwingUp) and obj.__module__ == module]
    if len(found) != 1:
        raise SubmissionError(f'{path.name}: expected one SwingUp subclass in the file, found '
                              f"{found or 'none'}; name it as {path.name}:Class")
    return f'{path}:{found[0]}'


def load_swing_up(submission: Path | str) -> str:
    """The swing-up spec of ``submission`` ('file.py' or 'file.py:Class'); SubmissionError
    with the reason if it is no such file or does not load."""
    file, _, attr = str(submission).partition(':')
    path = Path(file).expanduser().resolve()
    if path.suffix != '.py':
        raise SubmissionError(f'{str(submission)!r}: a swing-up is a Python file, '
                              'swing_up.py or swing_up.py:Class')
    if not path.is_file():
        raise SubmissionError(f'no such swing-up file {str(path)!r}')
    try:
        spec = f'{path}:{attr}' if attr else _one_class(path)
        swing_up_class(spec)
    except LawSpecError as err:
        raise SubmissionError(f'the swing-up does not load: {err}') from err
    return spec


def exercise_settings(spec: str, rig: StudentRig) -> SupervisorSettings:
    """The supervisor of the check: the swing-up ``spec``, the conditional integrator with
    gains designed from the model at the student's target, no disturbance."""
    return SupervisorSettings(swing_up_method=spec, target_q1=rig.target_q1,
                              gain_source='model')


@dataclass(frozen=True)
class SwingUpRun:
    """One run: ``caught_s`` the first catch [s] (None: never), ``held_s`` the catch within
    `CATCH_WITHIN` s that was then held `HOLD` s (None: none), ``faults``: samples the
    swing-up raised or gave no number (``fault`` the last), ``error``: what stopped the run
    ('' if nothing)."""

    caught_s: float | None
    held_s: float | None
    faults: int
    fault: str
    error: str

    @property
    def succeeded(self) -> bool:
        return self.held_s is not None


def held_catch(t: np.ndarray, phase: np.ndarray, within: float = CATCH_WITHIN,
               hold: float = HOLD) -> tuple[float | None, float | None]:
    """(first catch, held catch) [s]: the first entry into balance, and the first entry
    within ``within`` s after which balance lasts ``hold`` s (None: none). t: (N,) [s];
    phase: (N,) indices into PHASES."""
    balance = phase == PHASES.index(BALANCE)
    starts = np.flatnonzero(balance & ~np.r_[False, balance[:-1]])
    first = float(t[starts[0]]) if starts.size else None
    for start in starts:
        if t[start] > within + 1e-9:
            break
        ends = np.flatnonzero(t >= t[start] + hold - 1e-9)
        if ends.size and balance[start:ends[0] + 1].all():
            return first, float(t[start])
    return first, None


def run_once(config: LoopConfig) -> SwingUpRun:
    """One run of ``config``, measured (any worker runs it)."""
    watched: list[Any] = []

    def watch(k: int, supervisor: Any) -> None:
        if k == 0:
            watched.append(supervisor)

    try:
        traj = simulate(config, on_sample=watch)
    except Exception as err:  # noqa: BLE001 - a user's swing-up may raise anything
        return SwingUpRun(None, None, 0, '', f'{type(err).__name__}: {err}')
    sup = watched[0]
    first, held = held_catch(traj.t, traj.phase)
    return SwingUpRun(first, held, sup.swing_up_faults, sup.last_swing_up_fault, '')


def run_swing_up(spec: str, rig: StudentRig, options: CheckOptions) -> list[SwingUpRun]:
    """``options.runs`` runs of the swing-up ``spec`` on ``rig``, on ``options.workers``."""
    duration = options.duration or CATCH_WITHIN + HOLD
    base = rig_loop_config(rig, LoopConfig(duration=duration,
                                           supervisor=exercise_settings(spec, rig)))
    configs = [perturbed(base, i) for i in range(options.runs)]
    if options.workers <= 1:
        return map_runs(run_once, configs)
    with lab_executor(options.workers) as pool:
        return map_runs(run_once, configs, pool)


def criteria_of(runs: Sequence[SwingUpRun]) -> list[Criterion]:
    """The criterion (share of runs caught in time and held) and the catch time beside its
    limit."""
    share = sum(r.succeeded for r in runs) / len(runs) if runs else 0.0
    caught = [r.caught_s if r.caught_s is not None else math.inf for r in runs]
    in_time = sum(c <= CATCH_WITHIN for c in caught)
    return [
        Criterion('caught and balanced', share, SHARE, 'share of runs',
                  bool(runs) and share >= SHARE - 1e-12,
                  f'at least {SHARE:.0%} of the runs caught within {CATCH_WITHIN:g} s and '
                  f'then balanced {HOLD:g} s ({sum(r.succeeded for r in runs)} of {len(runs)})'),
        Criterion('first catch', Spread.of([c for c in caught if c < math.inf]),
                  CATCH_WITHIN, 's', bool(runs) and in_time / len(runs) >= SHARE - 1e-12,
                  f'within {CATCH_WITHIN:g} s in at least {SHARE:.0%} of the runs '
                  f'({in_time} of {len(runs)}; the spread is over the runs caught at all)'),
    ]


def notes_of(runs: Sequence[SwingUpRun], rig: StudentRig) -> list[str]:
    notes = [f'your target: q1 = {rig.target_q1:.4f} rad, link 2 upright; the balance law: '
             'the conditional integrator, gains from the model']
    faulty = [r for r in runs if r.faults]
    if faulty:
        notes.append(f'your swing-up raised or gave no finite number in {len(faulty)} of '
                     f'{len(runs)} runs (0 V then): {faulty[-1].fault}')
    stopped = [r for r in runs if r.error]
    if stopped:
        notes.append(f'{len(stopped)} of {len(runs)} runs stopped: {stopped[0].error}')
    return notes


def check(submission: Path, rig: StudentRig, options: CheckOptions) -> CheckResult:
    """Grade the swing-up at ``submission`` on ``rig`` (SubmissionError if it does not load
    or its supervisor does not build)."""
    spec = load_swing_up(submission)
    try:
        Supervisor(exercise_settings(spec, rig))
    except ValueError as err:
        raise SubmissionError(f'the swing-up does not build: {err}') from err
    runs = run_swing_up(spec, rig, replace(options, runs=max(options.runs, 1)))
    return CheckResult('swing-up', rig.student, criteria_of(runs), None, notes_of(runs, rig))


EXERCISE = Exercise(
    'swing-up', 'swing your rig up from hanging to the catch with a swing-up of your own',
    'a swing-up file: swing_up.py[:Class] (one SwingUp subclass)',
    'docs/course/swing-up.md', check)
