"""Declaring a setting once: name, default, range or choices, description (ROS-free).

A `ParamSpec` is the one declaration of a setting. The nodes turn it into a ROS parameter
(`pendubot_msgs_py.node_params.descriptor`), the command-line tools
check their options against it, and the supervisor and the balance laws validate their
values with it, so a range is written in one place.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass
import math
from typing import Any

ParamValue = bool | int | float | str | tuple[float, ...]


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
        kind = type(self.default)
        if kind is tuple:
            self._check_array(value)
            return
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            raise ValueError(f'{self.name} must be of type {kind.__name__}, '
                             f'got {type(value).__name__} {value!r}')
        if kind is float and not math.isfinite(value):
            raise ValueError(f'{self.name} must be a finite number, got {value!r}')
        for bounds in (self.float_range, self.int_range):
            if bounds and not bounds[0] <= value <= bounds[1]:
                raise ValueError(
                    f'{self.name} = {value!r} is outside the range [{bounds[0]}, {bounds[1]}]')
        if self.choices and value not in self.choices:
            raise ValueError(f'{self.name} = {value!r} is not one of {self.choices}')

    def _check_array(self, value: Any) -> None:
        n = len(self.default)
        if (not isinstance(value, tuple) or len(value) != n
                or not all(type(v) is float for v in value)):
            raise ValueError(f'{self.name} must be {n} floats (a double array), got {value!r}')
        for v in value:
            if not math.isfinite(v):
                raise ValueError(f'{self.name} values must be finite, got {value!r}')
            if self.float_range and not self.float_range[0] <= v <= self.float_range[1]:
                raise ValueError(f'{self.name} = {value!r} has a value outside '
                                 f'[{self.float_range[0]}, {self.float_range[1]}]')
