"""Command-line options checked before anything starts, against the ranges the nodes use.

An option that becomes a node parameter is checked against that node's own `ParamSpec`
(range, choices, type; the unit is the one its description gives) and against the node's
check of a whole set of values (`NODE_PARAMETERS`): the node's declaration is the one
source of what it accepts. ``-p [node:]name:=value`` ROS arguments for the lab's nodes
are checked the same way (`check_ros_args`). The ROS limits come from rclpy (namespaces)
and `isolation` (domain ids); a tool's own limits (durations, counts) are stated where it
checks them. A bad value is refused with one line naming the option, the value and what
is valid, and exit status 2, before any process starts::

    start_graph: error: --rate 0: must be in 50..5000 Hz

`LabArgumentParser` makes argparse's own refusals (an unknown option, a malformed number)
one line too. An output that cannot be written is refused the same way (`check_output`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Mapping, Sequence
import math
import os
from pathlib import Path
import re
import shlex
import tempfile
from typing import Any, NoReturn

from rclpy.exceptions import InvalidNamespaceException
from rclpy.validate_namespace import validate_namespace
import yaml

from pendubot_controller import controller_node
from pendubot_controller.laws import MODES
from pendubot_controller.supervisor import Supervisor, SupervisorSettings
from pendubot_lab.recording.bag import METADATA_FILE
from pendubot_lab.rig.isolation import ROS_DOMAIN_ID_RANGE
from pendubot_lab.rig.launcher import command_executable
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
#: TCP ports a server may be given (0: any free one).
PORT_RANGE = (0, 65535)


class LabArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose every refusal is one line, ``prog: error: ...``, status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'{self.prog}: error: {message}\n')


def shown(value: object) -> str:
    """``value`` as the refusal shows it: numbers plainly, odd strings quoted."""
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, str) and (not value or value.split() != [value]):
        return repr(value)
    return str(value)


def range_text(low: float, high: float = math.inf, unit: str = '', above: bool = False) -> str:
    """``'must be in 50..5000 Hz'``, ``'must be at least 1'``, ``'must be greater than 6 s'``."""
    suffix = f' {unit}' if unit else ''
    if math.isinf(high):
        return f"must be {'greater than' if above else 'at least'} {shown(low)}{suffix}"
    return f'must be in {shown(low)}..{shown(high)}{suffix}'


def refuse(parser: argparse.ArgumentParser, option: str, value: object, why: str) -> NoReturn:
    """Refuse ``option``'s ``value``: one line, exit status 2."""
    parser.error(f'{option} {shown(value)}: {why}')


def check_range(parser: argparse.ArgumentParser, option: str, value: float | None,
                low: float, high: float = math.inf, unit: str = '',
                above: bool = False) -> None:
    """Refuse ``value`` unless it is finite and in [low, high] ((low, high] with ``above``);
    None (an option not given) passes."""
    if value is None:
        return
    if not (math.isfinite(value) and (value > low if above else value >= low) and value <= high):
        refuse(parser, option, value, range_text(low, high, unit, above))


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
            return range_text(*bounds, unit=spec_unit(spec))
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


def check_parameter(parser: argparse.ArgumentParser, option: str, value: object, node: str,
                    name: str) -> None:
    """Refuse ``option``'s ``value`` unless ``node`` takes it for its parameter ``name``."""
    why = spec_refusal(node_spec(node, name), value)
    if why:
        refuse(parser, option, value, why)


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
    candidate = {name: spec.default for name, spec in specs.items()}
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


def law_refusal(spec: str) -> str | None:
    """Why no supervisor balances with the law ``spec`` (its integrator mode, passed on
    unchanged), None if one does: a supervisor is built with it, so the law's own checks
    speak (a user's law may raise anything while it is built)."""
    try:
        Supervisor(SupervisorSettings(integrator_mode=spec))
    except Exception as err:  # noqa: BLE001 - the reason is the refusal
        return str(err) or type(err).__name__
    return None


def check_law(parser: argparse.ArgumentParser, option: str, spec: str | None) -> None:
    """Refuse a balance law (``--law SPEC``) the supervisor cannot be built with; None
    (the option not given) passes."""
    if spec is None:
        return
    why = law_refusal(spec)
    if why:
        refuse(parser, option, spec, why)


def check_command(parser: argparse.ArgumentParser, option: str, text: str) -> list[str]:
    """The words of a command of one's own (split as a shell would); refuses one that
    cannot be split, is empty, or whose program cannot be found
    (`launcher.command_executable`), also a ``python FILE.py`` whose file is missing."""
    try:
        words = shlex.split(text)
    except ValueError as err:
        refuse(parser, option, text, f'cannot be split into words: {err}')
    if not words:
        refuse(parser, option, text, 'names no program')
    try:
        command_executable(words[0])
    except FileNotFoundError as err:
        refuse(parser, option, text, f'cannot be run: {err}')
    if (os.path.basename(words[0]).startswith('python') and len(words) > 1
            and words[1].endswith('.py') and not os.path.isfile(words[1])):
        refuse(parser, option, text, f'cannot be run: no such file {words[1]!r}')
    return words


def check_namespace(parser: argparse.ArgumentParser, option: str, namespace: str) -> None:
    """Refuse a namespace ROS would refuse ('' and ``'/'``: the root, pass)."""
    if not namespace.strip('/'):
        return
    try:
        validate_namespace('/' + namespace.lstrip('/'))
    except InvalidNamespaceException as err:
        reason = str(err).split('\n')[0].removeprefix('Invalid namespace: ').rstrip(':')
        refuse(parser, option, namespace, reason)


def check_domain_id(parser: argparse.ArgumentParser, option: str, domain_id: int | None) -> None:
    """Refuse a ``ROS_DOMAIN_ID`` outside `isolation.ROS_DOMAIN_ID_RANGE`."""
    check_range(parser, option, domain_id, *ROS_DOMAIN_ID_RANGE)


def check_port(parser: argparse.ArgumentParser, option: str, port: int) -> None:
    """Refuse a port outside `PORT_RANGE`."""
    check_range(parser, option, port, *PORT_RANGE)


def output_problem(path: Path | str, directory: bool = True) -> str | None:
    """Why ``path`` cannot be written as an output directory (or, ``directory=False``, a
    file), None if it can: the nearest existing folder on the way must let this process
    create in it, which is tried (a folder made and removed at once)."""
    path = Path(os.path.abspath(path))
    if path.exists() and path.is_dir() != directory:
        return 'it is a file, not a directory' if directory else 'it is a directory'
    folder = path if directory and path.is_dir() else path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        return f'{folder} is a file, not a directory'
    try:
        os.rmdir(tempfile.mkdtemp(prefix='.write-probe-', dir=folder))
    except OSError as err:
        return f'nothing can be created in {folder} ({err.strerror})'
    if path.is_file() and not os.access(path, os.W_OK):
        return 'it cannot be overwritten'
    return None


def check_output(parser: argparse.ArgumentParser, option: str, path: Path | str,
                 directory: bool = True) -> None:
    """Refuse an output that cannot be written (see `output_problem`)."""
    problem = output_problem(path, directory)
    if problem:
        refuse(parser, option, str(path), f'cannot be written: {problem}')


def check_recording_output(parser: argparse.ArgumentParser, option: str, path: Path) -> None:
    """Refuse a recording's output (`bag_writer.open_writer`: a ``.mcap`` file, else a bag
    directory) that cannot be written, or a directory that holds files but no bag: writing
    a bag replaces the recording in its directory (its ``.mcap`` files), so only a new or
    empty directory or a bag is taken."""
    directory = path.suffix != '.mcap'
    check_output(parser, option, path, directory)
    if directory and path.is_dir() and any(path.iterdir()) \
            and not (path / METADATA_FILE).exists():
        refuse(parser, option, str(path), 'holds files but no bag: give a new or empty '
               'directory, or a bag to replace')
