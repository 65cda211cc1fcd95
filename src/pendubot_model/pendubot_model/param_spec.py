"""Declaring a setting once: name, default, range or choices, description (ROS-free).

A `ParamSpec` is the one declaration of a setting. The nodes turn it into a ROS parameter
(`pendubot_msgs_py.node_params.descriptor`), the command-line tools
check their options against it, and the supervisor and the balance laws validate their
values with it, so a range is written in one place. `number`, `integer`, `text`, `floats`
and `flag` read one value of a checked set by its type.
"""

from __future__ import annotations

from array import array
from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Any, TypeVar

ParamValue = bool | int | float | str | tuple[float, ...]
_T = TypeVar('_T', bool, int, float, str, tuple)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (its type is the parameter's type), description.

    float_range / int_range: inclusive (low, high) bounds enforced by ROS as well;
    choices: the allowed strings; read_only: settable only at start-up. A tuple default
    makes a double-array parameter of that fixed length, float_range then bounding each
    element (checked here; ROS checks ranges of scalars only).
    """

    name: str
    default: ParamValue
    description: str
    float_range: tuple[float, float] | None = None
    int_range: tuple[int, int] | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def __post_init__(self) -> None:
        kind = type(self.default)
        for given, kinds in (('float_range', (float, tuple)), ('int_range', (int,)),
                             ('choices', (str,))):
            if getattr(self, given) is not None and kind not in kinds:
                raise TypeError(f'{self.name}: {given} needs a default of type '
                                f"{' or '.join(k.__name__ for k in kinds)}, "
                                f'got {kind.__name__} {self.default!r}')

    def coerce(self, value: Any) -> Any:
        """``value`` as ROS hands it over (a list for an array, an int for a whole float),
        in this parameter's Python type where that is lossless; anything else unchanged."""
        if isinstance(self.default, tuple) and isinstance(value, (list, tuple, array)):
            return tuple(value)
        if isinstance(self.default, float) and isinstance(value, int) \
                and not isinstance(value, bool):
            return float(value)
        return value

    def check(self, value: Any) -> None:
        """Raise ValueError if ``value`` is not acceptable for this parameter on its own."""
        if isinstance(self.default, tuple):
            self._check_array(value, len(self.default))
            return
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            raise ValueError(f'{self.name} must be of type {kind.__name__}, '
                             f'got {type(value).__name__} {value!r}')
        # value is of the default's type, and a range goes with a number (__post_init__)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f'{self.name} must be a finite number, got {value!r}')
        for bounds in (self.float_range, self.int_range):
            if bounds and isinstance(value, (int, float)) \
                    and not bounds[0] <= value <= bounds[1]:
                raise ValueError(
                    f'{self.name} = {value!r} is outside the range [{bounds[0]}, {bounds[1]}]')
        if self.choices and value not in self.choices:
            raise ValueError(f'{self.name} = {value!r} is not one of {self.choices}')

    def _check_array(self, value: Any, n: int) -> None:
        if (not isinstance(value, tuple) or len(value) != n
                or not all(type(v) is float for v in value)):
            raise ValueError(f'{self.name} must be {n} floats (a double array), got {value!r}')
        for v in value:
            if not math.isfinite(v):
                raise ValueError(f'{self.name} values must be finite, got {value!r}')
            if self.float_range and not self.float_range[0] <= v <= self.float_range[1]:
                raise ValueError(f'{self.name} = {value!r} has a value outside '
                                 f'[{self.float_range[0]}, {self.float_range[1]}]')


def _typed(values: Mapping[str, ParamValue], name: str, kind: type[_T], what: str) -> _T:
    value = values[name]
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise TypeError(f'{name} is {what} parameter, got {type(value).__name__} {value!r}')
    return value


def number(values: Mapping[str, ParamValue], name: str) -> float:
    """The value of float parameter ``name`` in ``values``; TypeError if it is no float."""
    return _typed(values, name, float, 'a float')


def integer(values: Mapping[str, ParamValue], name: str) -> int:
    """The value of integer parameter ``name`` (TypeError for any other type, bool too)."""
    return _typed(values, name, int, 'an integer')


def text(values: Mapping[str, ParamValue], name: str) -> str:
    """The value of string parameter ``name``; TypeError if it is no string."""
    return _typed(values, name, str, 'a string')


def flag(values: Mapping[str, ParamValue], name: str) -> bool:
    """The value of bool parameter ``name``; TypeError if it is no bool."""
    return _typed(values, name, bool, 'a bool')


def floats(values: Mapping[str, ParamValue], name: str) -> tuple[float, ...]:
    """The value of double-array parameter ``name``; TypeError unless it is a tuple of
    floats."""
    value = _typed(values, name, tuple, 'a double-array')
    if not all(isinstance(v, float) for v in value):
        raise TypeError(f'{name} is a double-array parameter, got {value!r}')
    return value
