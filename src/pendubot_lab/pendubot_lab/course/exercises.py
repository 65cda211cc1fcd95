"""The course's exercises by id: what ``lab list``, ``lab check`` and ``lab grade`` run.

Each exercise is one module of this wing exposing ``EXERCISE`` (a `grading.Exercise`).
"""

from __future__ import annotations

from pendubot_lab.course import (
    balance_exercise,
    conditional_exercise,
    identify_exercise,
    integral_exercise,
    swing_up_exercise,
)
from pendubot_lab.course.grading import Exercise

#: id -> exercise, in the course's order.
EXERCISES: dict[str, Exercise] = {e.id: e for e in (
    identify_exercise.EXERCISE,
    balance_exercise.EXERCISE,
    integral_exercise.EXERCISE,
    conditional_exercise.EXERCISE,
    swing_up_exercise.EXERCISE,
)}


def exercise(name: str) -> Exercise:
    """The exercise ``name``; ValueError naming it and the known ids."""
    try:
        return EXERCISES[name]
    except KeyError:
        raise ValueError(f'unknown exercise {name!r}; the exercises are '
                         f"{', '.join(EXERCISES)}") from None
