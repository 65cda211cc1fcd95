"""Start the Pendubot lab graph (sim, observer, controller) as three processes.

Prints a live status line (phase, q1, q2, voltage, sigma) a few times a second, stops
every node on Ctrl-C or SIGTERM within 5 s, and exits non-zero if a node died. In real
time it warns when more than 1 % of the samples of a second came late (the machine does
not keep the rate), then at most once a minute with the count of late samples since.
--view serves the rig to Foxglove (see scripts/view.py). --record DIR records it
(scripts/record.py) to the bag directory DIR and its CSV DIR.csv; in lockstep the sim
waits for that recorder before step 0 and never runs far ahead of it, so the recording
holds every step from 0.
--controller-command 'CMD ...' runs a program of one's own (any executable, e.g. a node in
another language) in place of the lab's controller, with the same ROS arguments (namespace,
``use_sim_time`` in lockstep, the -p routing) and the same watch, stop and --restart.
Anything after ``--`` is passed to every node as ROS arguments, e.g.
``-- -p pendubot_sim:hidden_torque:=0.3`` or ``-- --log-level warn``. A value a node would
refuse (an option's or a ``-p`` one's) is refused before anything starts: one line naming
it and the valid range, exit status 2.

    scripts/start_graph.py --clock lockstep --law conditional --mu 0.15 \\
        --disturbance -1.6 --duration 60
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Set
from pathlib import Path
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from typing import IO

import rclpy
from rclpy.signals import SignalHandlerOptions

from pendubot_controller.controller_node import ALIASES
from pendubot_controller.laws import MODES
from pendubot_controller.supervisor import SWING_UP_METHODS, SupervisorSettings
from pendubot_lab.cli.option_refusals import (
    LabArgumentParser,
    check_command,
    check_port,
    check_range,
    check_recording_output,
    refuse,
)
from pendubot_lab.cli.parameter_checks import (
    check_law,
    check_parameter,
    check_params_files,
    check_ros_args,
    check_spec,
    check_swing_up,
    law_arguments,
)
from pendubot_lab.cli.shared_options import (
    DefaultsHelpFormatter,
    add_clock,
    add_nice,
    add_rate,
    add_rig_options,
)
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_lab.rig.launcher import (
    GraphOptions,
    GraphProcesses,
    executable,
    namespace_remap,
    node_parameter_values,
    param_argument,
    start_child,
)
from pendubot_lab.rig.status_monitor import LateWatch, StatusMonitor
from pendubot_lab.studies.thesis import CONDITIONAL_PARAMETERS, THESIS_DISTURBANCE
from pendubot_lab.view.live_view import DEFAULT_PORT
from pendubot_msgs_py.names import CONTROLLER_NODE, SIM_NODE
from pendubot_msgs_py.node_tools import SignalStop

#: The controller's defaults, which the options default to.
DEFAULTS = SupervisorSettings()
#: The conditional law's mu as it declares it: --mu's default and range.
MU = CONDITIONAL_PARAMETERS['mu']
#: option (its dest) -> its spellings, the node and the parameters (the first found) that a
#: parameter file may set in its place.
FILE_OPTIONS = {
    'clock': (('--clock',), SIM_NODE, ('clock_mode',)),
    'rate': (('--rate',), SIM_NODE, ('rate_hz',)),
    'mode': (('--law', '--mode'), CONTROLLER_NODE, ('integrator_mode',)),
    'swing_up': (('--swing-up',), CONTROLLER_NODE, ('swing_up_method',)),
    'mu': (('--mu',), CONTROLLER_NODE, ('mu', 'law.mu')),
    'disturbance': (('--disturbance',), CONTROLLER_NODE, ('disturbance_voltage',)),
}


def parse_args(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    ros_args: list[str] = []
    if '--' in argv:
        i = argv.index('--')
        argv, ros_args = argv[:i], argv[i + 1:]
    parser = LabArgumentParser(description=__doc__, formatter_class=DefaultsHelpFormatter)
    add_clock(parser)
    parser.add_argument('--law', '--mode', dest='mode', metavar='SPEC',
                        default=DEFAULTS.integrator_mode,
                        help=f"balance law: {', '.join(MODES)}, or package.module:attr or "
                        'path/file.py:attr of your own (docs/controllers.md); --mode is '
                        'another name of --law')
    parser.add_argument('--swing-up', dest='swing_up', metavar='SPEC',
                        default=DEFAULTS.swing_up_method,
                        help=f"swing-up: {', '.join(SWING_UP_METHODS)}, another registered "
                        'name, or package.module:Class or path/file.py:Class of your own '
                        "(docs/swing-up.md); the controller's swing_up_method")
    parser.add_argument('--mu', type=float, default=MU.default,
                        help="boundary layer of the conditional integrator, the controller's "
                        'law.mu (set as its alias mu)')
    parser.add_argument('--disturbance', type=float, default=DEFAULTS.disturbance_voltage,
                        help='disturbance added to the balance law [V] (thesis: '
                        f'{THESIS_DISTURBANCE:g})')
    add_rate(parser, real_time=True)
    parser.add_argument('--duration', type=float, default=0.0,
                        help='simulated seconds, then stop (0 = until stopped)')
    add_rig_options(parser)
    parser.add_argument('--restart', action='store_true',
                        help='restart a node that died instead of stopping the graph')
    add_nice(parser, None)
    parser.add_argument('--quiet', action='store_true', help='no live status line')
    parser.add_argument('--view', action='store_true',
                        help='serve the rig to Foxglove over its WebSocket protocol')
    parser.add_argument('--view-port', type=int, default=DEFAULT_PORT,
                        help='port of the Foxglove WebSocket server (with --view)')
    parser.add_argument('--record', type=Path, metavar='DIR', default=None,
                        help='record the rig to this bag directory and DIR.csv (lockstep: '
                        'complete from step 0)')
    parser.add_argument('--controller-command', metavar="'CMD ...'", default=None,
                        help='run this command (split as a shell would, any executable) in '
                        "place of the lab's controller node; it gets the nodes' ROS "
                        'arguments and --disturbance as -p disturbance_voltage:=V')
    args = parser.parse_args(argv)
    check_options(parser, args, ros_args, given_options(argv))
    return args, ros_args


def given_options(argv: list[str]) -> set[str]:
    """The options written on the command line ``argv`` (``--rate 500``, ``--rate=500``)."""
    return {arg.partition('=')[0] for arg in argv if arg.startswith('--')}


def take_file_values(args: argparse.Namespace, given: set[str]) -> None:
    """An option not given takes the value a parameter file sets for its parameter (so
    that the starter runs the rig the file describes: its clock, its rate, its law)."""
    for dest, (spellings, node, names) in FILE_OPTIONS.items():
        if node == CONTROLLER_NODE and args.controller_words is not None:
            continue
        if given & set(spellings):
            continue
        values = args.file_values.get(node, {})
        name = next((n for n in names if n in values), None)
        if name is not None:
            setattr(args, dest, values[name])


def check_options(parser: argparse.ArgumentParser, args: argparse.Namespace,
                  ros_args: list[str], given: Set[str] = frozenset()) -> None:
    """Refuse a value a node would refuse, or the starter cannot use, before anything
    starts (one line, exit status 2); ``given``: the options written out (`given_options`),
    which win over a parameter file's values (the others take them, `take_file_values`)."""
    args.controller_words = controller_words(parser, args)
    own_nodes = (CONTROLLER_NODE,) if args.controller_words is not None else ()
    args.file_values = check_params_files(parser, ros_args, args.namespace, own_nodes)
    take_file_values(args, set(given))
    check_law(parser, '--law', args.mode, law_arguments(ros_args))
    check_swing_up(parser, '--swing-up', args.swing_up)
    check_spec(parser, '--mu', args.mu, MU)
    check_parameter(parser, '--disturbance', args.disturbance, CONTROLLER_NODE,
                    'disturbance_voltage')
    check_range(parser, '--duration', args.duration, 0.0, unit='s')
    check_port(parser, '--view-port', args.view_port)
    if args.record is not None:
        check_recording_output(parser, '--record', args.record)
    base = {node: {**values, **args.file_values.get(node, {})}
            for node, values in node_parameter_values(graph_options(args, ros_args)).items()}
    check_ros_args(parser, ros_args, base, own_nodes=own_nodes)


def controller_words(parser: argparse.ArgumentParser, args: argparse.Namespace
                     ) -> list[str] | None:
    """The words of --controller-command (None without it), `check_command`-ed; refuses a
    --law (--mode), --swing-up or --mu with it, which only the lab's controller has."""
    if args.controller_command is None:
        return None
    words = check_command(parser, '--controller-command', args.controller_command)
    for name, value, default in (('--law', args.mode, DEFAULTS.integrator_mode),
                                 ('--swing-up', args.swing_up, DEFAULTS.swing_up_method),
                                 ('--mu', args.mu, MU.default)):
        if value != default:
            refuse(parser, name, value, "sets the lab's controller, which --controller-command "
                   'replaces')
    return words


def graph_options(args: argparse.Namespace, ros_args: list[str]) -> GraphOptions:
    """The graph the options ask for.

    The sim waits for the monitor's true_state subscription (in real time for the loop to
    be closed too), so --duration and the status line count from step 0 and the status
    line shows the rig from its first sample, the swing-up too, however long the nodes
    take to find each other; in lockstep it waits for the recorder of --record as well.
    """
    sim: dict[str, object] = {'wait_for_true_state_subscribers': 1}
    if args.clock == 'lockstep' and args.record is not None:
        sim['wait_for_recorders'] = 1
    node_params: dict[str, dict[str, object]] = {SIM_NODE: sim}
    if args.swing_up != DEFAULTS.swing_up_method:
        node_params[CONTROLLER_NODE] = {'swing_up_method': args.swing_up}
    opts = GraphOptions(clock=args.clock, mode=args.mode, mu=args.mu,
                        disturbance=args.disturbance, rate=args.rate,
                        namespace=args.namespace, domain_id=args.domain_id,
                        ros_args=ros_args, nice=args.nice,
                        node_params=node_params,
                        controller_command=getattr(args, 'controller_words', None))
    opts.ros_args = [*ros_args, *starter_wins(opts, getattr(args, 'file_values', {}))]
    return opts


def starter_wins(opts: GraphOptions, file_values: Mapping[str, Mapping[str, object]]
                 ) -> list[str]:
    """``-p node:name:=value`` for each parameter the starter sets to a value other than a
    parameter file's (an option written out, ``use_sim_time`` of its clock): after the file
    in the nodes' arguments, so that it wins (rcl applies them in order)."""
    out: list[str] = []
    for node, values in node_parameter_values(opts).items():
        if node == CONTROLLER_NODE and opts.controller_command is not None:
            continue
        given = file_values.get(node, {})
        for name, value in values.items():
            # an alias (mu) is one parameter with its law's (law.mu): both must agree
            for each in (name, ALIASES[name]) if name in ALIASES else (name,):
                if each in given and given[each] != value:
                    flag, item = param_argument(each, value)
                    out += [flag, f'{node}:{item}']
    return out


#: [s] the recorder of --record closes its recording and writes its CSV within this.
RECORDER_STOP_TIMEOUT = 60.0


def start_view(args: argparse.Namespace) -> subprocess.Popen:
    """The live view (the ``view`` tool, scripts/view.py) of this rig, as a process that
    ends with the starter (`start_child`)."""
    command = [executable('view', 'pendubot_lab'), '--port', str(args.view_port),
               '--namespace', args.namespace]
    if args.domain_id is not None:
        command += ['--domain-id', str(args.domain_id)]
    return start_child(command, localhost_only_env(args.domain_id))


def start_recorder(args: argparse.Namespace, log: IO[str]) -> subprocess.Popen:
    """The recorder (the ``record`` tool, scripts/record.py) of --record, as a process that
    ends with the starter; its output goes to ``log``."""
    command = [executable('record', 'pendubot_lab'), '--output', str(args.record),
               '--namespace', args.namespace]
    if args.clock == 'lockstep':
        command.append('--sim-time')
    if args.controller_words is not None:
        command.append('--no-controller-state')
    if args.domain_id is not None:
        command += ['--domain-id', str(args.domain_id)]
    return start_child(command, localhost_only_env(args.domain_id), stdout=log,
                       stderr=subprocess.STDOUT)


def stop_child(child: subprocess.Popen, timeout: float) -> None:
    """SIGINT, then SIGKILL after ``timeout`` s (the view, the recorder)."""
    if child.poll() is None:
        child.send_signal(signal.SIGINT)
        try:
            child.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def main(argv: list[str] | None = None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    lockstep = args.clock == 'lockstep'
    graph = GraphProcesses(graph_options(args, ros_args))
    stopping = SignalStop()
    rclpy.init(args=['--ros-args', *namespace_remap(args.namespace)] if args.namespace else None,
               domain_id=args.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    monitor = StatusMonitor(staged=True, namespace=args.namespace,
                            late_watch=None if lockstep else LateWatch(args.rate),
                            own_controller=args.controller_words is not None)
    record_log = tempfile.TemporaryFile('w+') if args.record is not None else None
    graph.start()
    view = start_view(args) if args.view else None
    recorder = start_recorder(args, record_log) if record_log is not None else None
    own = ('' if args.controller_words is None
           else f'; {CONTROLLER_NODE}: {shlex.join(args.controller_words)}')
    print(f"started {', '.join(f'{n} (pid {p})' for n, p in graph.pids().items())}{own}",
          flush=True)
    exit_code = 0
    last_print = 0.0
    last_width = 0
    try:
        while stopping.why is None:
            rclpy.spin_once(monitor, timeout_sec=0.05)
            monitor.poll()
            while monitor.warnings:
                print('\n' + monitor.warnings.pop(0), file=sys.stderr, flush=True)
            if args.restart:  # a node that dies after this look is restarted at the next
                for node, code in graph.restart_dead().items():
                    left = graph.segments_removed.pop(node, 0)
                    removed = f'; removed the {left} shared-memory segment(s) it left' \
                        if left else ''
                    print(f'\n{node} died (exit code {code}); restarted it '
                          f'(pid {graph.pids()[node]}, restart {graph.restarts[node]}){removed}',
                          file=sys.stderr, flush=True)
            elif dead := graph.dead():
                print(f'\nnode(s) died: {dead}', file=sys.stderr, flush=True)
                exit_code = 1
                break
            if args.duration > 0 and monitor.elapsed() >= args.duration:
                stopping.request('duration reached')
            now = time.monotonic()
            if not args.quiet and now - last_print > 0.25:
                last_print = now
                tty = sys.stdout.isatty()
                line = monitor.status_line()
                # on a terminal, blank out what a longer line before left behind
                print(line.ljust(last_width) if tty else line, end='\r' if tty else '\n',
                      flush=True)
                last_width = len(line)
    finally:
        codes = graph.stop()
        if view is not None:
            stop_child(view, 3.0)
        # the recorder after the nodes: it takes what they sent last
        if recorder is not None and record_log is not None:
            stop_child(recorder, RECORDER_STOP_TIMEOUT)
            record_log.seek(0)
            for line in record_log.read().splitlines():
                if line.startswith(('stopped', 'error', 'Traceback')) or ' samples in ' in line:
                    print(f'\nrecorder: {line}', flush=True)
            record_log.close()
        monitor.destroy_node()
        rclpy.try_shutdown()
    left = sum(graph.segments_removed.values())
    removed = f'; removed {left} shared-memory segment(s) of killed nodes' if left else ''
    print(f"\nstopped ({stopping.why or 'a node died'}): "
          f'exit codes {codes}{removed}', flush=True)
    return exit_code


if __name__ == '__main__':
    sys.exit(main())
