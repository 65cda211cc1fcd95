"""Declaring, validating and caching node parameters, the same way in every node.

A node lists its parameters as `ParamSpec`s and gives one ``validate`` function that sees
the full candidate set of values (current values with the requested changes applied) and
raises ``ValueError`` with a reason a person understands. `ParameterBank` declares them
with a ``ParameterDescriptor`` (description, range, read-only, choices in the
description), refuses a change in the on-set callback (``successful=False`` and the
reason; nothing changes) and, after a successful set, refreshes its cached values and
calls the node's ``apply`` with the changes. ``use_sim_time`` cannot change after start-up:
the lab's nodes choose their loop behaviour (lockstep or not) from it when they start.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Mapping
from dataclasses import dataclass
import math
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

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

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if isinstance(self.default, tuple):
            text += f' ({len(self.default)} floats'
            if self.float_range:
                text += f', each in [{self.float_range[0]:g}, {self.float_range[1]:g}]'
            text += ')'
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        d = ParameterDescriptor(name=self.name, description=text, read_only=self.read_only)
        if self.float_range and not isinstance(self.default, tuple):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.float_range[0]), to_value=float(self.float_range[1]),
                step=0.0)]
        if self.int_range:
            d.integer_range = [IntegerRange(from_value=int(self.int_range[0]),
                                            to_value=int(self.int_range[1]), step=1)]
        if self.choices:
            d.additional_constraints = f"one of: {', '.join(self.choices)}"
        return d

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


class ParameterBank:
    """Declared parameters of one node with validation and a cache of current values.

    validate(candidate) raises ValueError to refuse; apply(changes) is called after a
    successful set with only the changed names.
    """

    def __init__(self, node: Node, specs: list[ParamSpec],
                 validate: Callable[[Mapping[str, ParamValue]], None] | None = None,
                 apply: Callable[[Mapping[str, ParamValue]], None] | None = None) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._validate = validate
        self._apply = apply
        self.values: dict[str, ParamValue] = {}
        self.use_sim_time = node.get_parameter('use_sim_time').value
        for spec in specs:
            param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
            self.values[spec.name] = self._coerce(spec, param.value)
        for spec in specs:
            spec.check(self.values[spec.name])
        if validate is not None:
            validate(dict(self.values))
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    @staticmethod
    def _coerce(spec: ParamSpec, value: Any) -> ParamValue:
        return spec.coerce(value)

    def __getitem__(self, name: str) -> ParamValue:
        return self.values[name]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        candidate = dict(self.values)
        try:
            for p in params:
                spec = self._specs.get(p.name)
                if spec is None:
                    if p.name == 'use_sim_time' and p.value != self.use_sim_time:
                        raise ValueError('use_sim_time is fixed at start-up: the node chose '
                                         'its clock and loop behaviour from it')
                    continue  # e.g. start_type_description_service: ROS handles it
                if spec.read_only:
                    raise ValueError(f'{p.name} is read-only (set it at start-up)')
                value = self._coerce(spec, p.value)
                spec.check(value)
                candidate[p.name] = value
            if self._validate is not None:
                self._validate(candidate)
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        changes = {p.name: self._coerce(self._specs[p.name], p.value)
                   for p in params if p.name in self._specs}
        changes = {k: v for k, v in changes.items() if v != self.values[k]}
        self.values.update(changes)
        if changes and self._apply is not None:
            self._apply(changes)
