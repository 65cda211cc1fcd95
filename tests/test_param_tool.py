"""ParamClient and scripts/param_tool.py against a small rclpy node in another process."""

import os
from pathlib import Path
import subprocess
import sys
import threading

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pendubot_lab.rig.param_client import (
    TYPE_NAMES,
    NodeNotFoundError,
    ParamClient,
    ParameterNotSetError,
    parse_value,
)

from testkit.processes import spawn

pytestmark = pytest.mark.graph

REPO_ROOT = Path(__file__).resolve().parents[1]
PARAM_TOOL = REPO_ROOT / 'scripts' / 'param_tool.py'
TARGET = 'param_target'

TARGET_NODE = """
import sys
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class Target(Node):
    def __init__(self):
        super().__init__(sys.argv[1])
        self.declare_parameter('gain', 1.0, ParameterDescriptor(description='loop gain [V/rad]'))
        self.declare_parameter('label', 'hello')
        self.declare_parameter('count', 3)
        self.declare_parameter('enabled', True)
        self.declare_parameter('weights', [0.5, 1.5])
        self.declare_parameter('mode', 'lockstep', ParameterDescriptor(read_only=True))
        self.add_on_set_parameters_callback(self.on_set)

    def on_set(self, params):
        for p in params:
            if p.name == 'gain' and p.value < 0.0:
                return SetParametersResult(successful=False, reason='gain must not be negative')
        return SetParametersResult(successful=True)


rclpy.init()
node = Target()
print('ready', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


@pytest.fixture(scope='module')
def target():
    """A running node ``/param_target`` in a child process (domain and discovery inherited)."""
    proc = spawn([sys.executable, '-c', TARGET_NODE, TARGET], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        yield TARGET
    finally:
        # A plain rclpy.spin node with rclpy's own signal handling: on a busy machine it
        # has been seen to outlast SIGTERM by more than 10 s; it is only the test's target.
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope='module')
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def client(target, context):
    node = Node('param_test_client', context=context)
    param_client = ParamClient(node, target, timeout=10.0)
    param_client.wait_for_node()
    yield param_client
    param_client.destroy()
    node.destroy_node()


def test_list(client):
    names = client.list()
    assert {'gain', 'label', 'count', 'enabled', 'weights', 'mode'} <= set(names)
    assert names == sorted(names)


def test_get_returns_python_values(client):
    assert client.get_many(['label', 'count', 'enabled', 'weights', 'mode']) == {
        'label': 'hello', 'count': 3, 'enabled': True, 'weights': [0.5, 1.5],
        'mode': 'lockstep',
    }


def test_set_accepted_and_refused(client):
    result = client.set('gain', 2.5)
    assert result.successful, result.reason
    assert client.get('gain') == 2.5
    refused = client.set('gain', -1.0)
    assert not refused.successful
    assert refused.reason == 'gain must not be negative'
    assert client.get('gain') == 2.5  # a refused value changes nothing


def test_set_refusals_of_the_node_itself(client):
    read_only = client.set('mode', 'realtime')
    assert not read_only.successful and 'read-only' in read_only.reason
    wrong_type = client.set('gain', 'fast')
    assert not wrong_type.successful and 'type' in wrong_type.reason.lower()
    undeclared = client.set('no_such_parameter', 1)
    assert not undeclared.successful and undeclared.reason
    assert client.get('mode') == 'lockstep'


def test_describe(client):
    descriptor = client.describe('gain')
    assert descriptor.name == 'gain'
    assert descriptor.type == TYPE_NAMES['double']
    assert descriptor.description == 'loop gain [V/rad]'
    assert client.describe('mode').read_only


def test_undeclared_parameter_raises(client):
    with pytest.raises(ParameterNotSetError, match='no_such_parameter'):
        client.get('no_such_parameter')
    with pytest.raises(ParameterNotSetError, match='no_such_parameter'):
        client.describe('no_such_parameter')


def test_missing_node_raises(context):
    node = Node('param_test_lonely', context=context)
    missing = ParamClient(node, '/no_such_node', timeout=0.3)
    try:
        with pytest.raises(NodeNotFoundError, match='/no_such_node not found'):
            missing.list()
    finally:
        missing.destroy()
        node.destroy_node()


def test_client_on_a_node_spun_elsewhere(target, context):
    node = Node('param_test_spun', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    threaded = ParamClient(node, '/' + target, timeout=10.0)
    try:
        assert threaded.get('label') == 'hello'
        assert threaded.set('label', 'world').successful
        assert threaded.get('label') == 'world'
        assert threaded.set('label', 'hello').successful
    finally:
        threaded.destroy()
        executor.shutdown()
        spinner.join(timeout=5)
        node.destroy_node()


@pytest.mark.unit
@pytest.mark.parametrize('text, forced, expected', [
    ('true', None, True), ('FALSE', None, False), ('3', None, 3), ('-0.5', None, -0.5),
    ('1e-3', None, 1e-3), ('conditional', None, 'conditional'), ('[1, 2]', None, [1, 2]),
    ('[1, 2.5]', None, [1.0, 2.5]), ('[a, b]', None, ['a', 'b']), ('3', 'double', 3.0),
    ('3', 'string', '3'), ('true', 'string', 'true'), ('1,2', 'integer_array', [1, 2]),
])
def test_parse_value(text, forced, expected):
    value = parse_value(text, forced)
    assert value == expected and type(value) is type(expected)


@pytest.mark.unit
@pytest.mark.parametrize('text, forced', [('abc', 'double'), ('1.5', 'integer'),
                                          ('1', 'bool'), ('1', 'complex')])
def test_parse_value_rejects(text, forced):
    with pytest.raises(ValueError):
        parse_value(text, forced)


# --- the command-line tool --------------------------------------------------------------------

def tool(*args: str, direct: bool = False) -> subprocess.CompletedProcess:
    """Run param_tool.py, with the venv's python or (``direct``) through its shebang."""
    env = dict(os.environ)
    if direct:
        env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
        command = [str(PARAM_TOOL), *args]
    else:
        command = [sys.executable, str(PARAM_TOOL), *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=60, env=env)


def test_cli_list_get_describe(target):
    listed = tool('--timeout', '10', 'list', target, direct=True)
    assert listed.returncode == 0, listed.stderr
    assert 'gain' in listed.stdout.split()
    got = tool('--timeout', '10', 'get', target, 'weights')
    assert (got.returncode, got.stdout.strip()) == (0, '[0.5, 1.5]')
    described = tool('--timeout', '10', 'describe', target, 'mode')
    assert described.returncode == 0
    assert 'Type: string' in described.stdout and 'Read only: true' in described.stdout


def test_cli_set_and_refusal(target):
    accepted = tool('--timeout', '10', 'set', target, 'gain', '4')  # int sent as double
    assert accepted.returncode == 0, accepted.stderr
    assert tool('--timeout', '10', 'get', target, 'gain').stdout.strip() == '4.0'
    refused = tool('--timeout', '10', 'set', target, 'gain', '-2')
    assert refused.returncode == 1
    assert 'gain must not be negative' in refused.stderr
    forced = tool('--timeout', '10', 'set', target, 'gain', '5', '--type', 'string')
    assert forced.returncode == 1 and 'type' in forced.stderr.lower()
    assert tool('--timeout', '10', 'get', target, 'gain').stdout.strip() == '4.0'


def test_cli_undeclared_parameter_exits_1(target):
    result = tool('--timeout', '10', 'get', target, 'no_such_parameter')
    assert result.returncode == 1 and 'no_such_parameter' in result.stderr


def test_cli_missing_node_exits_2():
    result = tool('--timeout', '0.5', 'list', 'no_such_node')
    assert result.returncode == 2
    assert 'node /no_such_node not found' in result.stderr
