"""A law submission and its runs on a student's rig: what the law exercises share.

A submission is a balance law (docs/controllers.md) handed in as

- a law file ``path/law.py`` (its one law class) or ``path/law.py:Class``, with the values
  of the parameters it declares at their defaults; or
- a YAML file with exactly the keys ``law`` (a law file as above, relative to the YAML's
  folder) and ``parameters`` (a value for every parameter the law declares, but those the
  exercise sets itself).

`load_law` refuses a submission that does not load with a `SubmissionError` naming the
reason. `run_law` runs it (or a lab law) on the student's rig as an ensemble
(`ensemble.perturbed` members) and measures each run on what the rig's encoders read
(`measure_run`): whether the energy swing-up caught the arm and handed it to the law (its
capture, the lab's, held), whether the law then kept it balanced for ``hold`` seconds,
and the steady-state error (the mean over the window's last ``final_window`` seconds) and
IAE of q1 over that window (`metrics.final_value`, `metrics.iae`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np
import yaml

from pendubot_controller.law_api import law_factory, law_parameters, law_values
from pendubot_controller.law_registry import LawSpecError, load_object
from pendubot_controller.supervisor import BALANCE, PHASES, SupervisorSettings
from pendubot_lab.course.grading import CheckOptions, Spread, SubmissionError
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import lab_executor, map_runs, perturbed
from pendubot_lab.studies.metrics import final_value, iae
from pendubot_model.param_spec import ParamValue

#: [s] the lab's energy swing-up must have caught the arm for good within this.
CATCH_DEADLINE = 25.0
#: [s] the default window over which the steady-state error is the mean (metrics.WINDOW).
FINAL_WINDOW = 5.0
#: The keys of a YAML submission.
YAML_KEYS = ('law', 'parameters')


@dataclass(frozen=True)
class LawSubmission:
    """A loaded law submission: ``spec`` ('path/law.py:Class', absolute), ``values`` (the
    values of the parameters it declares, but those the exercise sets), ``source``: the
    file handed in."""

    spec: str
    values: tuple[tuple[str, ParamValue], ...]
    source: Path

    def law_params(self, **exercise: ParamValue) -> tuple[tuple[str, ParamValue], ...]:
        """`SupervisorSettings.law_params`: the submission's values, then ``exercise``'s
        for the parameters the law declares."""
        declared = {p.name for p in law_parameters(self.spec)}
        given = dict(self.values) | {k: v for k, v in exercise.items() if k in declared}
        return tuple(given.items())


def _law_class(path: Path) -> str:
    """'path:Class' for the one law class defined in the file ``path``."""
    module = str(load_object(f'{path}:__name__'))
    found = [name for name, obj in vars(sys.modules[module]).items()
             if isinstance(obj, type) and obj.__module__ == module
             and callable(getattr(obj, 'output', None)) and not name.startswith('_')]
    if len(found) != 1:
        raise SubmissionError(f'{path}: expected one law class (with output(e)) in the file, '
                              f"found {found or 'none'}; name it as {path.name}:Class")
    return f'{path}:{found[0]}'


def law_spec(where: str, base: Path) -> str:
    """The law spec of ``where`` ('law.py' or 'law.py:Class', relative to ``base``)."""
    file, _, attr = where.partition(':')
    path = (base / file).expanduser().resolve()
    if path.suffix != '.py':
        raise SubmissionError(f'{where!r}: a law is a Python file, law.py or law.py:Class')
    if not path.is_file():
        raise SubmissionError(f'no such law file {str(path)!r}')
    try:
        return f'{path}:{attr}' if attr else _law_class(path)
    except LawSpecError as err:
        raise SubmissionError(f'the law does not load: {err}') from err


def _read_yaml(path: Path) -> tuple[str, dict[str, Any]]:
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise SubmissionError(f'{path.name} is not readable YAML: {err}') from err
    if not isinstance(data, dict):
        raise SubmissionError(f'{path.name}: expected a mapping with the keys {YAML_KEYS}, '
                              f'got {type(data).__name__}')
    missing = [k for k in YAML_KEYS if k not in data]
    extra = sorted(str(k) for k in data if k not in YAML_KEYS)
    if missing or extra:
        raise SubmissionError(f'{path.name}: missing key(s) {missing}, extra key(s) {extra}; '
                              f'expected exactly {list(YAML_KEYS)}')
    law, params = data['law'], data['parameters'] if data['parameters'] is not None else {}
    if not isinstance(law, str) or not isinstance(params, dict):
        raise SubmissionError(f'{path.name}: law must be a file name and parameters a mapping, '
                              f'got {law!r} and {params!r}')
    return law, params


def load_law(path: Path, exercise_sets: Sequence[str] = (),
             required: Sequence[str] = ()) -> LawSubmission:
    """The law submission at ``path`` (see the module docstring); ``exercise_sets``: the
    parameters the exercise sets (a YAML must not give them), ``required``: parameters the
    law must declare. SubmissionError with the reason if it does not load."""
    text = str(path)
    file = Path(text.partition(':')[0] if text.partition(':')[2] and
                text.partition(':')[0].endswith('.py') else text)
    given: dict[str, Any] = {}
    if file.suffix in ('.yaml', '.yml'):
        if not file.is_file():
            raise SubmissionError(f'no such submission {str(file)!r}')
        where, given = _read_yaml(file)
        spec = law_spec(where, file.parent)
    else:
        spec = law_spec(text, Path.cwd())
    try:
        law_factory(spec)
        declared = [p.name for p in law_parameters(spec)]
    except LawSpecError as err:
        raise SubmissionError(f'the law does not load: {err}') from err
    lacking = [name for name in required if name not in declared]
    if lacking:
        raise SubmissionError(f'the law declares no parameter(s) {lacking}, which the '
                              f'exercise sets; it declares {declared or "none"}')
    if file.suffix in ('.yaml', '.yml'):
        missing = [n for n in declared if n not in given and n not in exercise_sets]
        extra = sorted(str(n) for n in given if n not in declared or n in exercise_sets)
        if missing or extra:
            raise SubmissionError(
                f'{file.name}: parameters missing {missing}, extra {extra} (the law declares '
                f'{declared}; the exercise sets {list(exercise_sets)})')
    try:
        values = law_values(spec, given)
    except ValueError as err:
        raise SubmissionError(f'{file.name}: {err}') from err
    kept = tuple((k, v) for k, v in values.items() if k not in exercise_sets)
    return LawSubmission(spec, kept, file.resolve())


# ---------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunMeasure:
    """One ensemble member on the encoders' angles: ``handed_over``: the lab's swing-up
    caught the arm and its capture gave it to the law within `CATCH_DEADLINE`;
    ``catch_s`` [s] the catch whose arm the law then held for the whole window (None: it
    did not), ``e_ss_deg`` the mean q1 error over the window's last ``final_window`` s
    [deg] (signed; `FINAL_WINDOW` unless the exercise says otherwise), ``iae_rad_s`` the
    integral of |q1 error| over the window [rad s];
    ``law_faults`` samples the law raised or gave no number (first: ``fault``); ``t``,
    ``q1_deg``: q1's error over the run, thinned, for figures."""

    handed_over: bool
    catch_s: float | None
    e_ss_deg: float | None
    iae_rad_s: float | None
    law_faults: int
    fault: str
    t: tuple[float, ...]
    q1_deg: tuple[float, ...]

    @property
    def balanced(self) -> bool:
        return self.catch_s is not None


def held_window(t: np.ndarray, phase: np.ndarray, handover: float, hold: float,
                deadline: float = CATCH_DEADLINE) -> tuple[bool, tuple[int, int] | None]:
    """(handed over, window): whether a catch before ``deadline`` [s] stayed in balance
    through its ``handover`` [s] (the capture, the lab's), and the (first, last) sample
    indices of the first such catch after which the phase stays balance ``handover`` +
    ``hold`` s (None: none). t: (N,) [s]; phase: (N,) indices into PHASES."""
    balance = phase == PHASES.index(BALANCE)
    starts = np.flatnonzero(balance & ~np.r_[False, balance[:-1]])
    handed = False
    for first in starts:
        if t[first] > deadline:
            break
        for span in (handover, handover + hold):
            ends = np.flatnonzero(t >= t[first] + span - 1e-9)
            if not (ends.size and balance[first:ends[0] + 1].all()):
                break
            if span == handover:
                handed = True
            else:
                return True, (int(first), int(ends[0]))
    return handed, None


def measure_run(job: tuple[LoopConfig, float, float]) -> RunMeasure:
    """One run of ``config`` measured over its held window of ``hold`` s, e_ss over its
    last ``final_window`` s: job = (config, hold, final_window). Runs on any worker."""
    config, hold, final_window = job
    watched: list[Any] = []

    def watch(k: int, supervisor: Any) -> None:
        if k == 0:
            watched.append(supervisor)

    traj = simulate(config, on_sample=watch)
    faults = int(getattr(watched[0], 'law_faults', 0)) if watched else 0
    fault = str(getattr(watched[0], 'last_law_fault', '') or '') if watched else ''
    q1_ref = config.supervisor.target_q1
    error = np.remainder(traj.y[:, 0] - q1_ref + math.pi, 2 * math.pi) - math.pi
    thin = slice(None, None, 25)
    trace = (tuple(traj.t[thin].tolist()), tuple(np.degrees(error[thin]).tolist()))
    settings = config.supervisor
    handover = settings.capture_time if settings.swing_up_method == 'energy' else 0.0
    handed, window = held_window(traj.t, traj.phase, handover, hold)
    if window is None:
        return RunMeasure(handed, None, None, None, faults, fault, *trace)
    first, last = window
    start = int(np.flatnonzero(traj.t >= traj.t[first] + handover - 1e-9)[0])
    t, e = traj.t[start:last + 1], error[start:last + 1]
    return RunMeasure(True, float(traj.t[first]),
                      math.degrees(final_value(t, e, window=final_window)),
                      iae(t, e, float(t[0])), faults, fault, *trace)


def rig_settings(spec: str, law_params: tuple[tuple[str, ParamValue], ...], target_q1: float,
                 disturbance: float) -> SupervisorSettings:
    """The supervisor on a student's rig: the energy swing-up, gains designed from the
    model for ``target_q1`` [rad], ``disturbance`` [V] added in balance."""
    return SupervisorSettings(integrator_mode=spec, law_params=law_params,
                              target_q1=target_q1, gain_source='model',
                              swing_up_method='energy', disturbance_voltage=disturbance)


def run_law(base: LoopConfig, settings: SupervisorSettings, hold: float,
            options: CheckOptions, final_window: float = FINAL_WINDOW) -> list[RunMeasure]:
    """``options.runs`` members (`ensemble.perturbed`) of ``base`` with ``settings``, each
    `CATCH_DEADLINE` + capture + ``hold`` s long (or options.duration), measured (e_ss over
    the held window's last ``final_window`` s); on ``options.workers`` processes."""
    duration = options.duration or CATCH_DEADLINE + settings.capture_time + hold
    config = replace(base, supervisor=settings, duration=duration)
    jobs = [(perturbed(config, i), hold, final_window) for i in range(options.runs)]
    if options.workers <= 1:
        return map_runs(measure_run, jobs)
    with lab_executor(options.workers) as pool:
        return map_runs(measure_run, jobs, pool)


def balanced_fraction(runs: Sequence[RunMeasure]) -> float:
    """The share of the runs handed over to the law in which it held the arm for the
    whole window (0 if none was handed over)."""
    handed = [r for r in runs if r.handed_over]
    return sum(r.balanced for r in handed) / len(handed) if handed else 0.0


def handover_notes(runs: Sequence[RunMeasure]) -> list[str]:
    """A note for runs in which the lab's swing-up never handed the arm to the law."""
    missed = sum(not r.handed_over for r in runs)
    if not missed:
        return []
    return [f"in {missed} of {len(runs)} runs the lab's energy swing-up did not hand the arm "
            f'to the law within {CATCH_DEADLINE:g} s (its capture missed); they do not count']


def abs_spread(values: Sequence[float | None]) -> Spread:
    """The `Spread` of |v| over the defined values."""
    return Spread.of([abs(v) for v in values if v is not None])


def fault_notes(runs: Sequence[RunMeasure]) -> list[str]:
    """A note for runs whose law raised or gave no number."""
    faulty = [r for r in runs if r.law_faults]
    if not faulty:
        return []
    return [f'the law raised or gave no finite number in {len(faulty)} of {len(runs)} runs '
            f'(0 V then, and the arm settles and is swung up again): {faulty[0].fault}']


def parameters_text(values: Mapping[str, ParamValue]) -> str:
    return ', '.join(f'{k} = {v}' for k, v in values.items()) or 'none'
