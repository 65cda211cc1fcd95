"""The ``identify`` exercise: excite the hanging arm and fit its parameters
(docs/course/identify.md).

The submission is a YAML mapping with exactly the keys of `KEYS`:

    th1: 0.0312        # th1..th5: numbers > 0 (the model's units, docs/design.md)
    th2: 0.0104
    th3: 0.0093
    th4: 0.2110
    th5: 0.0621
    viscous: [0.012, 0.0021]   # [shoulder, elbow] [V s/rad], numbers >= 0
    coulomb: [0.034, 0.0030]   # [shoulder, elbow] [V], numbers >= 0

`load_identification` refuses anything else with a `SubmissionError` naming the reason (not
YAML, not a mapping, a key missing or extra, a value that is not a number or out of its
range). The check compares each value with the student's hidden rig
(`StudentRig.params`): th1..th5 each within `TH_TOLERANCE` of the true value, each
friction coefficient within `FRICTION_TOLERANCE` (relative errors). All nine are
identifiable from the excitation's encoder data: the course key's least-squares fit lands
within 0.8 % (th) and 4.5 % (friction) of them on 10 students (docs/course/identify.md).
"""

from __future__ import annotations

from collections.abc import Mapping
import math
from numbers import Real
from pathlib import Path
from typing import Any

import yaml

from pendubot_lab.course.grading import (
    CheckOptions,
    CheckResult,
    Criterion,
    Exercise,
    SubmissionError,
)
from pendubot_lab.course.student_rig import StudentRig

#: The link parameters of the submission.
TH_KEYS = ('th1', 'th2', 'th3', 'th4', 'th5')
#: The friction coefficients, two each (shoulder, elbow).
FRICTION_KEYS = ('viscous', 'coulomb')
KEYS = TH_KEYS + FRICTION_KEYS
#: Each th_i must lie within this fraction of the true value.
TH_TOLERANCE = 0.02
#: Each friction coefficient must lie within this fraction of the true value.
FRICTION_TOLERANCE = 0.20
JOINTS = ('shoulder', 'elbow')


def _number(name: str, value: object, positive: bool) -> float:
    """``value`` as a float; SubmissionError naming ``name`` unless it is a finite real
    number > 0 (``positive``) or >= 0."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise SubmissionError(f'{name} = {value!r}: not a finite number')
    if value < 0.0 or (positive and value == 0.0):
        raise SubmissionError(f'{name} = {value!r}: must be {"> 0" if positive else ">= 0"}')
    return float(value)


def identification_values(data: object, where: str = 'the submission'
                          ) -> dict[str, float | tuple[float, float]]:
    """The submission's values (th_i: float, viscous and coulomb: (shoulder, elbow)) from
    the parsed YAML ``data``; SubmissionError with the reason for anything else."""
    if not isinstance(data, Mapping):
        raise SubmissionError(f'{where}: expected a mapping with the keys {", ".join(KEYS)}, '
                              f'got {type(data).__name__}')
    missing = [k for k in KEYS if k not in data]
    extra = sorted(str(k) for k in data if k not in KEYS)
    if missing or extra:
        raise SubmissionError(f'{where}: missing key(s) {missing}, extra key(s) {extra}; '
                              f'expected exactly {list(KEYS)}')
    values: dict[str, float | tuple[float, float]] = {
        k: _number(k, data[k], positive=True) for k in TH_KEYS}
    for key in FRICTION_KEYS:
        pair = data[key]
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise SubmissionError(f'{key} = {pair!r}: expected [shoulder, elbow], two numbers')
        values[key] = (_number(f'{key}[0] (shoulder)', pair[0], positive=False),
                       _number(f'{key}[1] (elbow)', pair[1], positive=False))
    return values


def load_identification(path: Path) -> dict[str, float | tuple[float, float]]:
    """The submission at ``path`` (module docstring); SubmissionError with the reason."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise SubmissionError(f'{path.name} is not readable YAML: {err}') from err
    return identification_values(data, path.name)


def relative_error(value: float, true: float) -> float:
    """|value - true| / true, in percent."""
    return 100.0 * abs(value - true) / abs(true)


def grade(values: Mapping[str, Any], rig: StudentRig) -> list[Criterion]:
    """One criterion per value: its relative error [%] against its tolerance."""
    true = rig.params()
    criteria = []
    for key in TH_KEYS:
        error = relative_error(float(values[key]), float(getattr(true, key)))
        criteria.append(Criterion(key, error, 100.0 * TH_TOLERANCE, '% error',
                                  error <= 100.0 * TH_TOLERANCE,
                                  f"within {TH_TOLERANCE:.0%} of your rig's {key}"))
    for key in FRICTION_KEYS:
        for joint, name in enumerate(JOINTS):
            error = relative_error(float(values[key][joint]), float(getattr(true, key)[joint]))
            criteria.append(Criterion(f'{key} {name}', error, 100.0 * FRICTION_TOLERANCE,
                                      '% error', error <= 100.0 * FRICTION_TOLERANCE,
                                      f"within {FRICTION_TOLERANCE:.0%} of your rig's "
                                      f'{key} friction ({name})'))
    return criteria


def check(submission: Path, rig: StudentRig, options: CheckOptions) -> CheckResult:
    """Grade the identification at ``submission`` on ``rig`` (SubmissionError if it does
    not load). ``options`` are not used: the check runs nothing."""
    values = load_identification(submission)
    return CheckResult('identify', rig.student, grade(values, rig), None,
                       ["each value is compared with your rig's hidden one; the relative "
                        'error is |yours - true| / true'])


EXERCISE = Exercise(
    'identify', "excite your rig's hanging arm and fit th1..th5 and its friction",
    'a YAML file of th1..th5, viscous: [shoulder, elbow] and coulomb: [shoulder, elbow]',
    'docs/course/identify.md', check)
