"""What every exercise's check gives back: criteria, each a measured value (a distribution over
an ensemble, or one number) beside its threshold, and the verdict.

An exercise (one module of this wing each) exposes ``EXERCISE``, an `Exercise`: its id, its
title, what a submission is, and ``check(submission, rig, options) -> CheckResult``. The
``lab`` tool runs them by id, writes the reports and grades rosters; it knows nothing of any
one exercise.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path

from pendubot_lab.course.student_rig import StudentRig


class SubmissionError(ValueError):
    """A submission that does not load (a malformed YAML, a law file that does not import,
    missing or extra parameters); its message is the reason, as ``lab check`` prints it."""


@dataclass(frozen=True)
class Spread:
    """A number from an ensemble: median, p5 and p95 over ``runs`` runs (units: the
    criterion's)."""

    median: float
    p5: float
    p95: float
    runs: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        """The median [p5, p95] of ``values`` (linear interpolation between order
        statistics); NaN for none."""
        ordered = sorted(float(v) for v in values)
        if not ordered:
            return cls(math.nan, math.nan, math.nan, 0)

        def quantile(q: float) -> float:
            position = q * (len(ordered) - 1)
            low = math.floor(position)
            high = min(low + 1, len(ordered) - 1)
            return ordered[low] + (ordered[high] - ordered[low]) * (position - low)

        return cls(quantile(0.5), quantile(0.05), quantile(0.95), len(ordered))

    def text(self, digits: int = 3) -> str:
        return (f'{self.median:.{digits}g} [{self.p5:.{digits}g}, {self.p95:.{digits}g}] '
                f'({self.runs} runs)')


@dataclass(frozen=True)
class Criterion:
    """One pass criterion: ``measured`` (a `Spread` or one number) against ``threshold``,
    both in ``unit``; ``passed`` is the verdict; ``rule`` says in words what passes (e.g.
    'median under 0.6 deg')."""

    name: str
    measured: Spread | float
    threshold: float
    unit: str
    passed: bool
    rule: str

    def text(self) -> str:
        value = (self.measured.text() if isinstance(self.measured, Spread)
                 else f'{self.measured:.4g}')
        verdict = 'pass' if self.passed else 'FAIL'
        return f'{self.name}: {value} {self.unit}; {self.rule} ({verdict})'


@dataclass
class CheckResult:
    """The outcome of one check: the criteria, and what ``lab check`` should draw
    (``figure(path)`` writes a PNG; None: no figure)."""

    exercise: str
    student: str
    criteria: list[Criterion]
    figure: Callable[[Path], None] | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return bool(self.criteria) and all(c.passed for c in self.criteria)

    def failing(self) -> list[Criterion]:
        return [c for c in self.criteria if not c.passed]


@dataclass(frozen=True)
class CheckOptions:
    """How hard a check tries: ``runs`` ensemble members, ``workers`` processes (1: in this
    one), ``duration`` [s] per run (None: the exercise's own)."""

    runs: int = 8
    workers: int = 1
    duration: float | None = None


@dataclass(frozen=True)
class Exercise:
    """One exercise of the course.

    id: as ``lab`` names it ('identify', 'balance', ...); title: one line; submission: what
    is handed in, in words ('a YAML file of th1..th5 and friction'); handout: the handout's
    path relative to the repository (docs/course/...); check: grades a submission on a
    student's rig, raising `SubmissionError` for one that does not load.
    """

    id: str
    title: str
    submission: str
    handout: str
    check: Callable[[Path, StudentRig, CheckOptions], CheckResult]
