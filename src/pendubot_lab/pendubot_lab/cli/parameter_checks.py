"""An option that becomes a node parameter, checked against the node's own declaration.

An option that becomes a node parameter is checked against that node's own `ParamSpec`
(range, choices, type; the unit is the one its description gives) and against the node's
check of a whole set of values (`NODE_PARAMETERS`): the node's declaration is the one
source of what it accepts. ``-p [node:]name:=value`` ROS arguments for the lab's nodes
are checked the same way (`check_ros_args`), and a balance law by building a supervisor
with it (`check_law`). A refusal is `option_refusals.refuse`'s one line, exit status 2::

    start_graph: error: --mu -1: must be in 0.0001..100
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Mapping, Sequence
import re
from typing import Any

import yaml

from pendubot_controller import controller_node
from pendubot_controller.laws import MODES
from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import Supervisor, SupervisorSettings
from pendubot_lab.cli.option_refusals import range_text, refuse
from pendubot_lab.rig.params_file import (
    matches,
    node_name,
    params_files,
    read_params_file,
    values_for,
)
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE
from pendubot_msgs_py.node_params import ParamSpec
from pendubot_observer import observer_node
from pendubot_sim import sim_node

Validate = Callable[[Mapping[str, Any]], None]
#: node -> (its parameters by name, its check of a whole set of values, if it has one)
NODE_PARAMETERS: dict[str, tuple[dict[str, ParamSpec], Validate | None]] = {
    SIM_NODE: ({s.name: s for s in sim_node.PARAMETERS}, sim_node.validate_rig),
    OBSERVER_NODE: ({s.name: s for s in observer_node.PARAMETERS}, None),
    CONTROLLER_NODE: ({s.name: s for s in controller_node.PARAMETERS
                       + controller_node.law_parameter_specs(MODES)},
                      controller_node.validate_settings),
}
#: Parameters rclpy declares on every node itself.
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def node_spec(node: str, name: str) -> ParamSpec:
    """The `ParamSpec` of parameter ``name`` of the lab's ``node`` (KeyError if none)."""
    return NODE_PARAMETERS[node][0][name]


def spec_unit(spec: ParamSpec) -> str:
    """The unit the parameter's description gives (``'... [Hz]'`` -> ``'Hz'``), else ''."""
    found = re.findall(r'\[([^\[\]]+)\]', spec.description)
    return found[-1].split(',')[0].strip() if found else ''


def spec_refusal(spec: ParamSpec, value: object) -> str | None:
    """Why the node refuses ``value`` for ``spec`` (``'must be ...'``), None if it takes it.

    Whole numbers count as floats here (as a node's parameter service takes them); that ROS
    takes a start-up override only in the parameter's own type is `ros_type_refusal`'s.
    """
    value = spec.coerce(value)
    if isinstance(value, tuple) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                        for v in value):
        value = tuple(float(v) for v in value)
    try:
        spec.check(value)
    except ValueError as err:
        bounds = spec.float_range or spec.int_range
        if spec.choices:
            return f"must be one of {', '.join(spec.choices)}"
        if isinstance(spec.default, tuple):
            each = range_text(*spec.float_range, unit=spec_unit(spec)).removeprefix('must be ') \
                if spec.float_range else 'finite'
            return f'must be {len(spec.default)} numbers, each {each}'
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
        if bounds and numeric and type(value) is type(spec.default):
            low, high = bounds
            return range_text(low, high, unit=spec_unit(spec))
        return str(err)
    return None


def ros_type_refusal(spec: ParamSpec, value: object) -> str | None:
    """Why ROS refuses ``value`` as an override of ``spec`` by its type alone: ROS takes an
    override only in the parameter's own type (500 for a double parameter is an integer,
    and the node fails at start-up), None if the type is right."""
    if isinstance(spec.default, float) and isinstance(value, int) \
            and not isinstance(value, bool):
        return f'must be a float (write {float(value)!r})'
    if isinstance(spec.default, tuple) and isinstance(value, list) \
            and any(isinstance(v, int) and not isinstance(v, bool) for v in value):
        floats = ','.join(repr(float(v)) for v in value)
        return f'must be {len(spec.default)} floats (write [{floats}])'
    return None


def check_spec(parser: argparse.ArgumentParser, option: str, value: object,
               spec: ParamSpec) -> None:
    """Refuse ``option``'s ``value`` unless the parameter declared by ``spec`` takes it."""
    why = spec_refusal(spec, value)
    if why:
        refuse(parser, option, value, why)


def check_parameter(parser: argparse.ArgumentParser, option: str, value: object, node: str,
                    name: str) -> None:
    """Refuse ``option``'s ``value`` unless ``node`` takes it for its parameter ``name``."""
    check_spec(parser, option, value, node_spec(node, name))


def is_law_parameter(node: str | None, name: str) -> bool:
    """True for a controller's ``law.<name>``: a balance law's own parameter, declared by
    the law the node runs (checked with the node's whole set of values)."""
    return node in (None, CONTROLLER_NODE) and name.startswith(controller_node.LAW_PREFIX)


def check_node_values(parser: argparse.ArgumentParser, what: str, node: str,
                      values: Mapping[str, object]) -> None:
    """Refuse ``values`` (on top of ``node``'s defaults) unless the node's check of a whole
    set of values takes them; ``what`` names the options that set them."""
    specs, validate = NODE_PARAMETERS[node]
    if validate is None:
        return
    candidate: dict[str, object] = {name: spec.default for name, spec in specs.items()}
    candidate.update({k: specs[k].coerce(v) if k in specs else v for k, v in values.items()
                      if k in specs or is_law_parameter(node, k)})
    try:
        validate(candidate)
    except ValueError as err:
        parser.error(f'{what}: {node} refuses it: {err}')


def parameter_overrides(ros_args: Sequence[str]) -> list[tuple[str, str | None, str, str]]:
    """(the argument, node name or None for every node, parameter, value text) of each
    ``-p``/``--param`` ``[node:]name:=value`` in ``ros_args``; the argument is '' for one
    that is not of that form."""
    found = []
    args = iter(ros_args)
    for arg in args:
        if arg not in ('-p', '--param'):
            continue
        item = next(args, '')
        target, sep, text = item.partition(':=')
        node, _, name = target.rpartition(':')
        node = node.rsplit('/', 1)[-1]
        found.append((item if sep and name else '', None if node in ('', '*', '**') else node,
                      name, text))
    return found


def check_ros_args(parser: argparse.ArgumentParser, ros_args: Sequence[str],
                   base: Mapping[str, Mapping[str, object]],
                   own_nodes: Collection[str] = ()) -> None:
    """Refuse a ``-p`` ROS argument the lab's nodes would refuse (read as YAML, as ROS reads
    it): a value of the wrong type or out of range, or a name the node it names does not
    have; then check each node's whole set of values, ``base`` (node -> what the tool sets)
    with the ``-p`` ones. ``own_nodes``: lab node names that run a program of the user's
    own (``--controller-command``), whose parameters are not checked."""
    lab = [node for node in NODE_PARAMETERS if node not in own_nodes]
    merged = {node: dict(values) for node, values in base.items() if node in lab}
    given: dict[str, list[str]] = {}
    for item, node, name, text in parameter_overrides(ros_args):
        if not item:
            parser.error(f'-p {name or text}: must be [node:]name:=value')
        if node is not None and node not in lab:
            continue  # a node of the user's own
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
        for target in [node] if node else lab:
            spec = NODE_PARAMETERS[target][0].get(name)
            if spec is None and is_law_parameter(target, name):
                merged.setdefault(target, {})[name] = value
                given.setdefault(target, []).append(item)
                continue
            if spec is None:
                if node and name not in ROS_PARAMETERS:
                    refuse(parser, '-p', item, f'{node} has no parameter {name!r}')
                continue
            why = spec_refusal(spec, value) or ros_type_refusal(spec, value)
            if why:
                refuse(parser, '-p', item, why)
            merged.setdefault(target, {})[name] = value
            given.setdefault(target, []).append(item)
    for node, items in given.items():
        check_node_values(parser, '-p ' + ' -p '.join(items), node, merged[node])


def check_params_files(parser: argparse.ArgumentParser, ros_args: Sequence[str],
                       namespace: str = '', own_nodes: Collection[str] = ()
                       ) -> dict[str, dict[str, object]]:
    """What the ``--params-file`` files of ``ros_args`` set for each of the lab's nodes in
    ``namespace`` (node -> name -> value, the later file winning, as rcl applies them);
    refuses a file that cannot be read or is not of ROS's layout, and a value a node would
    refuse or a name it does not have, in one line naming the file, the node, the parameter
    and why. ``own_nodes``: lab node names that run a program of one's own (not checked)."""
    lab = [node for node in NODE_PARAMETERS if node not in own_nodes]
    contents = []
    for path in params_files(ros_args):
        try:
            content = read_params_file(path)
        except ValueError as err:
            parser.error(f'--params-file {err}')
        contents.append(content)
        for key, values in content.items():
            nodes = [n for n in lab if matches(key, node_name(namespace, n))]
            for name, value in values.items():
                known = [n for n in nodes if name in NODE_PARAMETERS[n][0]
                         or name in ROS_PARAMETERS or is_law_parameter(n, name)]
                if nodes and not known and ('*' not in key or len(nodes) > 1):
                    why = (f'{nodes[0]} has no parameter {name!r}' if len(nodes) == 1
                           else f'none of {", ".join(nodes)} has a parameter {name!r}')
                    parser.error(f'--params-file {path}: {key}: {name} {value!r}: {why}')
                for node in known:
                    spec = NODE_PARAMETERS[node][0].get(name)
                    why = '' if spec is None else (spec_refusal(spec, value)
                                                   or ros_type_refusal(spec, value) or '')
                    if why:
                        parser.error(f'--params-file {path}: {node}: {name} {value!r}: {why}')
    found = {node: values_for(contents, node_name(namespace, node)) for node in lab}
    for node, values in found.items():
        if values:
            check_node_values(parser, f'--params-file {" ".join(params_files(ros_args))}',
                              node, values)
    return found


def law_arguments(ros_args: Sequence[str]) -> dict[str, object]:
    """The balance-law parameters (``law.<name>``, without the prefix) that ``-p``
    arguments give the controller, read as YAML as ROS reads them."""
    found: dict[str, object] = {}
    for item, node, name, text in parameter_overrides(ros_args):
        if item and is_law_parameter(node, name):
            try:
                found[name[len(controller_node.LAW_PREFIX):]] = yaml.safe_load(text)
            except yaml.YAMLError:
                found[name[len(controller_node.LAW_PREFIX):]] = text
    return found


def law_refusal(spec: str, law_args: Mapping[str, object] | None = None) -> str | None:
    """Why no supervisor balances with the law ``spec`` (its integrator mode, passed on
    unchanged) and those of ``law_args`` (name -> value) that it declares, None if one
    does: a supervisor is built with it, so the law's own checks speak (a user's law may
    raise anything while it is built)."""
    try:
        given: dict[str, Any] = dict(law_args or {})  # as typed: the law checks them
        params = law_params_of(spec, given)
        Supervisor(SupervisorSettings(integrator_mode=spec, law_params=params))
    except Exception as err:  # noqa: BLE001 - the reason is the refusal
        return str(err) or type(err).__name__
    return None


def swing_up_refusal(spec: str) -> str | None:
    """Why no supervisor runs the swing-up ``spec`` (its swing_up_method), None if one
    does: a supervisor is built with it, so the swing-up's own constructor speaks."""
    try:
        Supervisor(SupervisorSettings(swing_up_method=spec))
    except Exception as err:  # noqa: BLE001 - the reason is the refusal
        return str(err) or type(err).__name__
    return None


def check_swing_up(parser: argparse.ArgumentParser, option: str, spec: str | None) -> None:
    """Refuse a swing-up (``--swing-up SPEC``) the supervisor cannot be built with; None
    (the option not given) passes."""
    if spec is None:
        return
    why = swing_up_refusal(spec)
    if why:
        refuse(parser, option, spec, why)


def check_law(parser: argparse.ArgumentParser, option: str, spec: str | None,
              law_args: Mapping[str, object] | None = None) -> None:
    """Refuse a balance law (``--law SPEC``) the supervisor cannot be built with, given
    the law parameters ``law_args`` (e.g. `law_arguments` of the ROS arguments); None (the
    option not given) passes."""
    if spec is None:
        return
    why = law_refusal(spec, law_args)
    if why:
        refuse(parser, option, spec, why)
