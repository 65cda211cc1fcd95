"""Starting the lab's three nodes as processes, without ROS launch.

`GraphOptions` says how the graph runs; `node_commands` turns it into the three command
lines (the nodes' executables with ``--ros-args``); `GraphProcesses` starts, watches and stops
them (SIGINT, then SIGTERM, then SIGKILL; never longer than ``stop_timeout`` in all). A
node that died by a signal (SIGKILL, a crash) cannot remove its Fast DDS shared-memory
segments: `GraphProcesses` notes what each node holds while it runs and removes what a
killed one left before it starts it again and when it stops the graph, leaving every
other process's segments alone (dds_segments.py).
Every process a starter starts (`start_child`: the nodes, the live view) ends when the
starter does, however it ends, SIGKILL included.
A lockstep rig in a namespace keeps its simulated time to itself: ``/clock`` is remapped
to ``<namespace>/clock`` for its three nodes (a node of your own that joins such a rig
with ``use_sim_time`` needs ``-r /clock:=clock`` too).
`GraphOptions.controller_command` runs any program in place of the lab's controller node,
started, watched and stopped as the lab's nodes are, with the same ROS arguments but none
of the lab controller's parameters (`node_parameter_values`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import IO, Any

from ament_index_python.packages import PackageNotFoundError, get_package_prefix
from rclpy.executors import Executor
from rclpy.task import Future
import yaml

from pendubot_controller.law_api import law_values
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.rig.dds_segments import SegmentNotes
from pendubot_lab.rig.isolation import localhost_only_env
from pendubot_lab.rig.params_file import (
    PARAMS_FILE_ARGS,
    node_name,
    read_params_file,
    values_for,
)
from pendubot_model.param_spec import number
from pendubot_model.run_defaults import SAMPLE_RATE_HZ
from pendubot_msgs_py.names import CLOCK_TOPIC, CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE
from pendubot_msgs_py.node_tools import PARENT_PID_ENV

NODES = (SIM_NODE, OBSERVER_NODE, CONTROLLER_NODE)
#: Niceness values Linux allows (inclusive), for `GraphOptions.nice`.
NICE_RANGE = (-20, 19)
#: The wrapper that arms a child's parent-death signal before it runs its command.
DIE_WITH_PARENT = Path(__file__).with_name('die_with_parent.py')


@dataclass
class GraphOptions:
    """How to run the graph (angles rad, voltages V, rates Hz)."""

    clock: str = 'realtime'
    mode: str = SupervisorSettings.integrator_mode
    #: The controller's ``mu`` (``law.mu``, the conditional law's boundary layer).
    mu: float = number(law_values('conditional', {}), 'mu')
    disturbance: float = SupervisorSettings.disturbance_voltage
    rate: float = SAMPLE_RATE_HZ
    namespace: str = ''
    domain_id: int | None = None
    ros_args: list[str] = field(default_factory=list)
    node_params: dict[str, dict[str, object]] = field(default_factory=dict)
    #: Niceness of the node processes (None: inherited). A real-time rig on a busy machine
    #: keeps its pace with e.g. -10, as a lab PC runs its control loop at a raised
    #: priority; a negative value needs the privilege (else the nodes run as usual).
    nice: int | None = None
    #: A program of one's own (its command's words) that runs in place of the lab's
    #: controller node, e.g. a node in another language (None: the lab's). Its first word is
    #: found by `command_executable`.
    controller_command: list[str] | None = None


def param_argument(name: str, value: object) -> list[str]:
    """``['-p', 'name:=value']`` with ``value`` written as ROS reads it back in its type."""
    if isinstance(value, bool):
        value = 'true' if value else 'false'
    elif isinstance(value, str) and yaml.safe_load(f'[{value}]') != [value]:
        value = json.dumps(value)  # read as YAML: quoted, it stays this string
    elif isinstance(value, float):
        value = repr(value)
    elif isinstance(value, (tuple, list)):
        value = '[' + ','.join(repr(float(v)) for v in value) + ']'
    return ['-p', f'{name}:={value}']


def namespace_remap(namespace: str) -> list[str]:
    """The ``-r __ns:=/<namespace>`` arguments (after ``--ros-args``); none for ''."""
    return ['-r', f"__ns:=/{namespace.lstrip('/')}"] if namespace else []


def node_parameter_values(opts: GraphOptions) -> dict[str, dict[str, object]]:
    """node -> the parameters its command line sets (before any ``opts.ros_args``).

    A controller of one's own (``opts.controller_command``) gets ``use_sim_time`` and, when
    it is not 0, the disturbance as the lab's controller names it, ``disturbance_voltage``:
    the thesis adds it to the control in the controller's software, so a node that
    declares it adds it itself (docs/interface.md#your-own-controller)."""
    lockstep = opts.clock == 'lockstep'
    controller: dict[str, object] = {'use_sim_time': lockstep}
    if opts.controller_command is None:
        controller.update(integrator_mode=opts.mode, mu=float(opts.mu),
                          disturbance_voltage=float(opts.disturbance),
                          rate_hz=float(opts.rate))
    elif opts.disturbance:
        controller['disturbance_voltage'] = float(opts.disturbance)
    params: dict[str, dict[str, object]] = {
        SIM_NODE: {'clock_mode': opts.clock, 'rate_hz': float(opts.rate)},
        OBSERVER_NODE: {'use_sim_time': lockstep},
        CONTROLLER_NODE: controller,
    }
    return {node: {**params[node], **opts.node_params.get(node, {})} for node in NODES}


def node_commands(opts: GraphOptions) -> dict[str, list[str]]:
    """Command line of each node (its executable as `executable` finds it)."""
    lockstep = opts.clock == 'lockstep'
    commands = {}
    for node, values in node_parameter_values(opts).items():
        if node == CONTROLLER_NODE and opts.controller_command is not None:
            command = opts.controller_command
            args = [command_executable(command[0]), *command[1:], '--ros-args']
        else:
            args = [executable(node, node), '--ros-args']  # each node is named as its package
        for name, value in values.items():
            args += param_argument(name, value)
        args += namespace_remap(opts.namespace)
        if opts.namespace and lockstep:
            # Simulated time is the rig's own: two lockstep rigs in one domain must not both
            # drive (and follow) the one /clock.
            args += ['-r', f'{CLOCK_TOPIC}:=clock']
        if opts.nice is not None:
            # Set before the process starts, so that every thread it creates (the DDS
            # threads too) inherits it.
            args = [shutil.which('nice') or 'nice', '-n', str(int(opts.nice))] + args
        own = node == CONTROLLER_NODE and opts.controller_command is not None
        commands[node] = args + ros_args_for(node, opts.ros_args, opts.namespace, own)
    return commands


def ros_args_for(node: str, ros_args: list[str], namespace: str = '',
                 own: bool = False) -> list[str]:
    """The ROS arguments for ``node`` of the user's: a ``-p <lab node>:name:=value`` goes to
    that node only, as ``-p name:=value`` (rcl matches such a prefix against the node's
    fully qualified name, so in a namespace it would reach no node); a ``--params-file
    FILE`` becomes, where it stands, the ``-p name:=value`` of what the file sets for the
    node in ``namespace`` (rcl applies a file's values for a node's own name after every
    ``-p``, wherever they stand; so the order of the arguments decides, as it reads), and
    stays as it is for a program of one's own (``own``); the rest goes to every node."""
    out: list[str] = []
    args = iter(ros_args)
    for arg in args:
        if arg in PARAMS_FILE_ARGS and not own:
            path = next(args, '')
            content = read_params_file(path)
            for name, value in values_for([content], node_name(namespace, node)).items():
                out += param_argument(name, value)
            continue
        if arg not in ('-p', '--param'):
            out.append(arg)
            continue
        item = next(args, '')
        target, sep, value = item.partition(':=')
        prefix, _, name = target.rpartition(':')
        if sep and prefix.rsplit('/', 1)[-1] in NODES:
            if prefix.rsplit('/', 1)[-1] == node:
                out += [arg, f'{name}:={value}']
        else:
            out += [arg, item]
    return out


def checkout_pythonpath(tree: Path, current: str = '') -> str:
    """``PYTHONPATH`` that puts the packages of another checkout ``tree`` (its ``src/*``)
    before ``current``: to run that tree's code with this environment's dependencies."""
    return os.pathsep.join([str(p) for p in sorted((tree / 'src').iterdir()) if p.is_dir()]
                           + ([current] if current else []))


def executable(name: str, package: str) -> str:
    """Path of the executable ``name`` of ``package``.

    In a ROS 2 workspace (``AMENT_PREFIX_PATH`` set, e.g. after sourcing a colcon install
    space's ``setup.bash``) that is ``<prefix>/lib/<package>/<name>``, found through the
    ament index as ``ros2 run`` finds it; else the console script beside the running
    interpreter (a virtual environment), else on ``PATH``.
    """
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:
            prefix = get_package_prefix(package)
        except PackageNotFoundError:
            pass
        else:
            candidate = os.path.join(prefix, 'lib', package, name)
            if os.access(candidate, os.X_OK):
                return candidate
    candidate = os.path.join(os.path.dirname(sys.executable), name)
    if os.access(candidate, os.X_OK):
        return candidate
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(
            f'executable {name!r} of {package} not found in the ament index, beside '
            f'{sys.executable} or on PATH; is the package installed?')
    return found


def command_executable(word: str) -> str:
    """The program that the first word of a command of one's own names: a path (with a
    ``/``) as it is, a name as the lab's nodes are found without a workspace, beside the
    running interpreter (so ``python`` is the one running the starter), else on ``PATH``.
    FileNotFoundError saying where it looked if there is none."""
    if '/' in word:
        if os.path.isfile(word) and os.access(word, os.X_OK):
            return word
        raise FileNotFoundError(f'{word}: no such executable file')
    candidate = os.path.join(os.path.dirname(sys.executable), word)
    if word and os.path.isfile(candidate) and os.access(candidate, os.X_OK):
        return candidate
    found = shutil.which(word) if word else None
    if found is None:
        raise FileNotFoundError(f'{word!r} not found beside {sys.executable} or on PATH')
    return found


def start_child(command: list[str], env: dict[str, str] | None = None,
                **popen_kw: Any) -> subprocess.Popen:
    """Start ``command`` in a session of its own, as a process that ends with this one.

    Two measures, so that it stops within a second or two of this process ending in any
    way (SIGKILL included, and while it is still starting):

    * run through `DIE_WITH_PARENT` (when called from the main thread: Linux signals the
      child when the thread that started it ends): the kernel sends it SIGTERM when this
      process ends, and it starts nothing if this process ended before the signal was armed;
    * ``$PENDUBOT_PARENT_PID`` (`PARENT_PID_ENV`) is this process's pid: the lab's nodes, the
      live view and the recorder watch it (``node_tools.watch_parent``), stop when it is gone
      and, if their shutdown hangs, end anyway.

    ``env``: the child's environment (default: this one's); ``popen_kw``: more arguments of
    ``subprocess.Popen``. The child is its own process group: stop it with ``os.killpg``.
    """
    env = dict(os.environ if env is None else env)
    env[PARENT_PID_ENV] = str(os.getpid())
    if threading.current_thread() is threading.main_thread():
        command = [sys.executable, '-I', '-S', str(DIE_WITH_PARENT), str(os.getpid()),
                   str(int(signal.SIGTERM)), *command]
    return subprocess.Popen(command, env=env, start_new_session=True, **popen_kw)


class GraphProcesses:
    """The three node processes of one graph; ``stdout``: where their output goes (a file
    or descriptor, their stderr too; None: this process's)."""

    def __init__(self, opts: GraphOptions, order: tuple[str, ...] = NODES,
                 stdout: int | IO[Any] | None = None) -> None:
        self.opts = opts
        self.order = order
        self.stdout = stdout
        self.env = localhost_only_env(opts.domain_id)
        self.commands = node_commands(opts)
        self.procs: dict[str, subprocess.Popen] = {}
        self.restarts: dict[str, int] = dict.fromkeys(NODES, 0)
        #: the Fast DDS segments each node holds, noted while it runs (`dead` looks every
        #: second), removed once it died by a signal (dds_segments.py)
        self.segments = SegmentNotes()
        #: node -> how many segments its last killed process left and were removed
        self.segments_removed: dict[str, int] = {}

    def start(self, delay: float = 0.0) -> None:
        """Start every node, in ``order``, ``delay`` seconds apart."""
        for i, node in enumerate(self.order):
            if i and delay:
                time.sleep(delay)
            self.start_node(node)

    def start_node(self, node: str) -> None:
        """Start ``node`` (again: the segments its last process left, if it died by a
        signal, are removed first)."""
        self._clean_up(node)
        self.procs[node] = start_child(
            self.commands[node], self.env, stdout=self.stdout,
            stderr=subprocess.STDOUT if self.stdout is not None else None)

    def dead(self) -> dict[str, int]:
        """Nodes that have exited, with their exit codes (and, at most once a second, a note
        of the segments the running ones hold)."""
        self.note_segments()
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def note_segments(self, force: bool = False) -> None:
        """Note the Fast DDS segments each running node holds (every second unless forced)."""
        self.segments.note({n: p.pid for n, p in self.procs.items() if p.poll() is None},
                           force)

    def _clean_up(self, node: str) -> None:
        """Remove the segments the last process of ``node`` left if a signal killed it."""
        proc = self.procs.get(node)
        if proc is not None and proc.returncode is not None and proc.returncode < 0:
            self.segments_removed[node] = len(self.segments.remove(node))

    def restart_dead(self) -> dict[str, int]:
        """Start again every node that has exited; return their old exit codes."""
        dead = self.dead()
        for node in dead:
            self.restarts[node] += 1
            self.start_node(node)
        return dead

    def spin_until(self, executor: Executor, done: Callable[[], bool], timeout: float,
                   what: str) -> None:
        """Spin ``executor`` (a probe of this graph) until ``done()``; RuntimeError when a
        node dies or after ``timeout`` wall seconds, naming ``what`` was awaited."""
        deadline = time.monotonic() + timeout
        while not done():
            dead = self.dead()
            if dead:
                raise RuntimeError(f'node(s) died while waiting for {what}: {dead}')
            if time.monotonic() > deadline:
                raise RuntimeError(f'timed out after {timeout:g} s waiting for {what}')
            executor.spin_until_future_complete(Future(), timeout_sec=0.05)

    def pids(self) -> dict[str, int]:
        return {n: p.pid for n, p in self.procs.items()}

    def stop(self, stop_timeout: float = 4.0) -> dict[str, int]:
        """Stop every node: SIGINT, then SIGTERM, then SIGKILL; return the exit codes."""
        deadline = time.monotonic() + stop_timeout
        self.note_segments(force=True)
        for sig, share in ((signal.SIGINT, 0.6), (signal.SIGTERM, 0.9), (signal.SIGKILL, 1.0)):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                break
            for p in alive:
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass
            until = time.monotonic() + (deadline - time.monotonic()) * share
            for p in alive:
                try:
                    p.wait(timeout=max(until - time.monotonic(), 0.01))
                except subprocess.TimeoutExpired:
                    pass
        for p in self.procs.values():
            if p.poll() is None:
                p.wait()
        for node in self.procs:
            self._clean_up(node)
        return {n: p.returncode for n, p in self.procs.items()}
