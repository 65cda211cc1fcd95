"""Declaring, validating and caching node parameters, the same way in every node.

A node lists its parameters as `ParamSpec`s and gives one ``validate`` function that sees
the full candidate set of values (current values with the requested changes applied) and
raises ``ValueError`` with a reason a person understands. `ParameterBank` declares them
with a ``ParameterDescriptor`` (description, range, read-only, choices in the
description), refuses a change in the on-set callback (``successful=False`` and the
reason; nothing changes) and, after a successful set, refreshes its cached values and
calls the node's ``apply`` with the changes. ``use_sim_time`` cannot change after start-up:
the lab's nodes choose their loop behaviour (lockstep or not) from it when they start.
A value is read by its type (``bank.number('epsilon')``, ``integer``, ``text``, ``floats``,
``flag``; TypeError for a parameter of another type) or as any type (``bank['epsilon']``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from pendubot_model import param_spec
from pendubot_model.param_spec import ParamSpec, ParamValue

__all__ = ['ParamSpec', 'ParamValue', 'ParameterBank', 'descriptor']


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: description (with an array's length and bounds and
    the choices written into it), read-only flag, range, choices."""
    text = spec.description
    if isinstance(spec.default, tuple):
        text += f' ({len(spec.default)} floats'
        if spec.float_range:
            text += f', each in [{spec.float_range[0]:g}, {spec.float_range[1]:g}]'
        text += ')'
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    d = ParameterDescriptor(name=spec.name, description=text, read_only=spec.read_only)
    if spec.float_range and not isinstance(spec.default, tuple):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.float_range[0]), to_value=float(spec.float_range[1]),
            step=0.0)]
    if spec.int_range:
        d.integer_range = [IntegerRange(from_value=int(spec.int_range[0]),
                                        to_value=int(spec.int_range[1]), step=1)]
    if spec.choices:
        d.additional_constraints = f"one of: {', '.join(spec.choices)}"
    return d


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
        self._declaring = False
        self.values: dict[str, ParamValue] = {}
        self.use_sim_time = node.get_parameter('use_sim_time').value
        for spec in specs:
            param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
            self.values[spec.name] = self._coerce(spec, param.value)
        for spec in specs:
            spec.check(self.values[spec.name])
        if validate is not None:
            validate(dict(self.values))
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def declare_more(self, specs: list[ParamSpec]) -> None:
        """Declare parameters after start-up (those not declared yet), e.g. a balance law's
        chosen while the node runs; validated like the others from then on.

        A start-up override of one (``-p law.r:=2.0``) is validated and becomes its value
        in `values`, without a call to ``apply``: the caller, which may still be building
        the node, takes the values from there.
        """
        self._declaring = True
        try:
            for spec in specs:
                if spec.name in self._specs:
                    continue
                self._specs[spec.name] = spec
                self.values[spec.name] = spec.default
                param = self._node.declare_parameter(spec.name, spec.default, descriptor(spec))
                self.values[spec.name] = self._coerce(spec, param.value)
        finally:
            self._declaring = False

    @staticmethod
    def _coerce(spec: ParamSpec, value: Any) -> ParamValue:
        return spec.coerce(value)

    def __getitem__(self, name: str) -> ParamValue:
        return self.values[name]

    def number(self, name: str) -> float:
        """The value of float parameter ``name``; TypeError if it is of another type."""
        return param_spec.number(self.values, name)

    def integer(self, name: str) -> int:
        """The value of integer parameter ``name``; TypeError if it is of another type."""
        return param_spec.integer(self.values, name)

    def text(self, name: str) -> str:
        """The value of string parameter ``name``; TypeError if it is of another type."""
        return param_spec.text(self.values, name)

    def flag(self, name: str) -> bool:
        """The value of bool parameter ``name``; TypeError if it is of another type."""
        return param_spec.flag(self.values, name)

    def floats(self, name: str) -> tuple[float, ...]:
        """The value of double-array parameter ``name``; TypeError if it is of another
        type."""
        return param_spec.floats(self.values, name)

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
        if changes and self._apply is not None and not self._declaring:
            self._apply(changes)
