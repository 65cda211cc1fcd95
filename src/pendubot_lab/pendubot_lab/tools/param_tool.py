"""List, get, set, describe and dump the parameters of a running ROS 2 node (like ``ros2
param``), and call the rig's services (like ``ros2 service call``).

    param_tool.py list NODE
    param_tool.py get NODE NAME
    param_tool.py set NODE NAME VALUE [--type TYPE]
    param_tool.py describe NODE NAME
    param_tool.py dump [NODE ...] [--namespace NS] [--output FILE]
    param_tool.py reset [SIM]
    param_tool.py enable true|false [CONTROLLER]

``dump`` writes every parameter of each NODE (default: the lab's three nodes, in
``--namespace``) in the layout of a ROS parameter file (``--params-file``), to FILE or
stdout. ``reset`` asks the sim (default ``pendubot_sim``) to put the arm at rest in its
initial state at the next step; ``enable false`` makes the controller (default
``pendubot_controller``) apply 0 V from the next sample, ``enable true`` settle and swing up
again. Each prints the node's answer.

NODE is a node name (``pendubot_controller``) or a fully qualified one
(``/rig1/pendubot_controller``). VALUE is read like ``ros2 param set`` does: ``true``/
``false`` -> bool, an integer -> int, a number -> float, ``[a, b]`` -> list, else string;
an integer given for a double parameter is sent as a double; ``--type`` forces a type.
Put ``--`` before a value like ``-1e-3`` that would read as an option.

Exit status: 0 done; 1 refused (the node's reason is printed: a refused value or call),
parameter not declared or bad value; 2 node not found, or no answer, within ``--timeout``,
or a bad option (refused in one line before anything starts, e.g. a ``--domain-id``
outside 0..232). Discovery is limited to this machine unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise.
"""

import argparse
from collections.abc import Callable
from functools import partial
import os
from pathlib import Path
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.node import Node

from pendubot_lab.cli.option_refusals import LabArgumentParser
from pendubot_lab.cli.shared_options import add_domain_id, add_namespace
from pendubot_lab.rig.param_client import (
    TYPE_NAMES,
    NoAnswerError,
    NodeNotFoundError,
    ParamClient,
    ParamClientError,
    parse_value,
    type_name,
)
from pendubot_lab.rig.params_file import dump_text, node_name
from pendubot_lab.rig.rig_services import enable, reset
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

EXIT_OK, EXIT_FAILED, EXIT_NOT_FOUND = 0, 1, 2


def format_value(value: Any) -> str:
    """Value as it would be typed: ``true``, ``0.25``, ``[1, 2]``, ``conditional``."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    if isinstance(value, bytes):
        return '[' + ', '.join(str(b) for b in value) + ']'
    return str(value)


def format_descriptor(descriptor) -> str:
    lines = [f'Parameter name: {descriptor.name}', f'  Type: {type_name(descriptor.type)}']
    if descriptor.description:
        lines.append(f'  Description: {descriptor.description}')
    if descriptor.additional_constraints:
        lines.append(f'  Constraints: {descriptor.additional_constraints}')
    if descriptor.read_only:
        lines.append('  Read only: true')
    if descriptor.dynamic_typing:
        lines.append('  Dynamic typing: true')
    for ranges in (descriptor.floating_point_range, descriptor.integer_range):
        for r in ranges:
            step = f', step {r.step}' if r.step else ''
            lines.append(f'  Range: {r.from_value} .. {r.to_value}{step}')
    return '\n'.join(lines)


#: [s] a dump asks again after this long without an answer: a node whose services were
#: just found may not have matched the reply reader yet, and then drops its answer.
RETRY_AFTER = 2.0


def every_value(client: ParamClient) -> dict[str, Any]:
    """Every parameter of ``client``'s node, by name."""
    return client.get_many(client.list())


def answered(ask: Callable[[], Any], client: ParamClient, deadline: float) -> Any:
    """What ``ask`` (a read-only request of ``client``) gets, asked again every
    `RETRY_AFTER` s without an answer until ``deadline`` (NoAnswerError after it)."""
    timeout, client.timeout = client.timeout, RETRY_AFTER
    try:
        while True:
            try:
                return ask()
            except NoAnswerError:
                if time.monotonic() + RETRY_AFTER > deadline:
                    raise
    finally:
        client.timeout = timeout


def dump(node: Node, args: argparse.Namespace) -> int:
    """Write every parameter of the nodes asked for as a parameter file."""
    targets = args.nodes or [node_name(args.namespace, n)
                             for n in (SIM_NODE, OBSERVER_NODE, CONTROLLER_NODE)]
    nodes = {}
    for i, target in enumerate(targets):
        # a node of its own for each client: a client spins its node in an executor of its
        # own, and a node stays bound to the first executor it was in
        asker = Node(f'{node.get_name()}_{i}', context=node.context,
                     start_parameter_services=False, enable_rosout=False)
        client = ParamClient(asker, target, timeout=args.timeout)
        try:
            client.wait_for_node()
            deadline = time.monotonic() + args.timeout
            nodes[client.target] = answered(partial(every_value, client), client, deadline)
        finally:
            client.destroy()
            asker.destroy_node()
    text = dump_text(nodes)
    if args.output is None:
        print(text, end='')
    else:
        args.output.write_text(text)
        print(f'wrote the parameters of {", ".join(nodes)} to {args.output}')
    return EXIT_OK


def call(node: Node, args: argparse.Namespace) -> int:
    """Call the sim's reset or the controller's enable; print its answer."""
    if args.command == 'reset':
        target = args.node or SIM_NODE
        ok, message = reset(node, target, args.timeout)
    else:
        target = args.node or CONTROLLER_NODE
        ok, message = enable(node, parse_value(args.on, 'bool'), target, args.timeout)
    print(f'{target}: {message}', file=sys.stdout if ok else sys.stderr)
    return EXIT_OK if ok else EXIT_FAILED


def run(client: ParamClient, args: argparse.Namespace) -> int:
    if args.command == 'list':
        for name in client.list():
            print(name)
    elif args.command == 'get':
        print(format_value(client.get(args.name)))
    elif args.command == 'describe':
        print(format_descriptor(client.describe(args.name)))
    else:
        value = parse_value(args.value, args.type)
        if args.type is None and isinstance(value, int) and not isinstance(value, bool):
            if client.describe(args.name).type == TYPE_NAMES['double']:
                value = float(value)
        result = client.set(args.name, value, args.type)
        if not result.successful:
            print(f'Setting parameter {args.name} on {client.target} refused: {result.reason}',
                  file=sys.stderr)
            return EXIT_FAILED
        print(f'Set parameter {args.name} = {format_value(value)}')
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser = LabArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='\n'.join(__doc__.splitlines()[2:]),
    )
    parser.add_argument('--timeout', type=float, default=5.0,
                        help='seconds to find the node and for each answer (default 5)')
    add_domain_id(parser)
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('list', help='names of all parameters').add_argument('node')
    for command in ('get', 'describe'):
        p = sub.add_parser(command, help=f'{command} one parameter')
        p.add_argument('node')
        p.add_argument('name')
    p = sub.add_parser('set', help='set one parameter (the node may refuse)')
    p.add_argument('node')
    p.add_argument('name')
    p.add_argument('value')
    p.add_argument('--type', choices=list(TYPE_NAMES), help='force the parameter type')
    p = sub.add_parser('dump', help='write the parameters of nodes as a parameter file')
    p.add_argument('nodes', nargs='*', metavar='NODE',
                   help="nodes to dump (default: the lab's three, in --namespace)")
    add_namespace(p)
    p.add_argument('--output', type=Path, default=None, help='file to write (default stdout)')
    p = sub.add_parser('reset', help="put the sim's arm at rest in its initial state")
    p.add_argument('node', nargs='?', default=None, metavar='SIM',
                   help=f'the sim node (default {SIM_NODE})')
    p = sub.add_parser('enable', help='switch the controller on (true) or off (false, 0 V)')
    p.add_argument('on', choices=('true', 'false'))
    p.add_argument('node', nargs='?', default=None, metavar='CONTROLLER',
                   help=f'the controller node (default {CONTROLLER_NODE})')
    args = parser.parse_args(argv)

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)

    context = Context()  # the middleware reads the environment at init
    rclpy.init(args=[], context=context, signal_handler_options=rclpy.SignalHandlerOptions.NO)
    node = Node(f'param_tool_{os.getpid()}', context=context, start_parameter_services=False,
                enable_rosout=False)
    client = None
    try:
        if args.command == 'dump':
            return dump(node, args)
        if args.command in ('reset', 'enable'):
            return call(node, args)
        client = ParamClient(node, args.node, timeout=args.timeout)
        return run(client, args)
    except (NodeNotFoundError, NoAnswerError) as error:
        print(error, file=sys.stderr)
        return EXIT_NOT_FOUND
    except (ParamClientError, ValueError, TypeError, OSError) as error:
        print(error, file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return EXIT_FAILED
    finally:
        if client is not None:
            client.destroy()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    sys.exit(main())
