"""Synchronous client of the standard parameter services of any ROS 2 node.

``ParamClient`` wraps a node of the caller and talks to ``<target>/list_parameters``,
``get_parameters``, ``set_parameters`` and ``describe_parameters``
(``rcl_interfaces/srv``), so it works against every rclpy or rclcpp node::

    client = ParamClient(node, 'pendubot_controller', timeout=5.0)
    client.get('mu')                      # 0.25
    result = client.set('mu', -1.0)       # SetParametersResult(successful=False, reason=...)

If the wrapped node is not in an executor, each call spins it in a private executor until
the answer arrives; if it already is in one, that executor must be spinning in another
thread and the call only waits. ``parse_value`` turns command-line text into a parameter
value the way ``ros2 param set`` does.
"""

from collections.abc import Sequence
import threading
import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.task import Future
import yaml

#: Type names accepted by ``parse_value`` and ``ParamClient.set`` and shown by ``type_name``.
TYPE_NAMES = {
    'bool': ParameterType.PARAMETER_BOOL,
    'integer': ParameterType.PARAMETER_INTEGER,
    'double': ParameterType.PARAMETER_DOUBLE,
    'string': ParameterType.PARAMETER_STRING,
    'byte_array': ParameterType.PARAMETER_BYTE_ARRAY,
    'bool_array': ParameterType.PARAMETER_BOOL_ARRAY,
    'integer_array': ParameterType.PARAMETER_INTEGER_ARRAY,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}
_NAMES_BY_TYPE = {code: name for name, code in TYPE_NAMES.items()}
_NAMES_BY_TYPE[ParameterType.PARAMETER_NOT_SET] = 'not set'


class ParamClientError(RuntimeError):
    """A parameter request could not be completed; ``str(error)`` says why."""


class NodeNotFoundError(ParamClientError):
    """The target node's parameter services did not appear within the timeout."""


class NoAnswerError(ParamClientError):
    """The target node did not answer a request within the timeout."""


class ParameterNotSetError(ParamClientError):
    """The parameter is not declared on the target node (or has no value)."""


def type_name(type_code: int) -> str:
    """Name of a ``ParameterType`` code, e.g. ``'double'``."""
    return _NAMES_BY_TYPE.get(type_code, f'unknown type {type_code}')


def _scalar(text: str) -> Any:
    """``true``/``false`` -> bool, decimal integer -> int, number -> float, else the text."""
    lowered = text.strip().lower()
    if lowered in ('true', 'false'):
        return lowered == 'true'
    try:
        return int(text, 10)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return text
    return value if any(c.isdigit() for c in text) or lowered in ('nan', 'inf', '-inf') else text


def _list_items(text: str) -> list[str] | None:
    """Items of a ``[a, b, ...]`` flow list as strings, or ``None`` if ``text`` is not one."""
    if not text.strip().startswith('['):
        return None
    try:
        items = yaml.load(text, Loader=yaml.BaseLoader)  # every scalar stays a string
    except yaml.YAMLError:
        return None
    if not isinstance(items, list) or not all(isinstance(item, str) for item in items):
        return None
    return items


def parse_value(text: str, type_: str | None = None) -> Any:
    """Turn command-line ``text`` into a parameter value.

    Without ``type_`` the type follows the text as in ``ros2 param set``: ``true``/``false``
    -> bool, an integer -> int, a number -> float, ``[a, b]`` -> a list of such values
    (ints are promoted to floats in a list with floats), anything else -> str. ``type_``
    (one of ``TYPE_NAMES``) forces the type and raises ``ValueError`` if the text is not one.
    """
    if type_ is None:
        items = _list_items(text)
        if items is None:
            return _scalar(text)
        values = [_scalar(item) for item in items]
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        if numbers and any(isinstance(v, float) for v in values):
            values = [float(v) for v in values]
        return values
    if type_ not in TYPE_NAMES:
        raise ValueError(f'unknown type {type_!r}; one of {", ".join(TYPE_NAMES)}')
    if type_ == 'string':
        return text
    if type_.endswith('_array'):
        items = _list_items(text)
        if items is None:
            items = [item.strip() for item in text.split(',')] if text.strip() else []
        if type_ == 'byte_array':
            return bytes(int(item) for item in items)
        return [parse_value(item, type_[:-len('_array')]) for item in items]
    value = _scalar(text)
    if type_ == 'bool' and isinstance(value, bool):
        return value
    if type_ == 'integer' and isinstance(value, int) and not isinstance(value, bool):
        return value
    if type_ == 'double' and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise ValueError(f'{text!r} is not a valid {type_} value')


def to_parameter_value(name: str, value: Any, type_: str | None = None):
    """``rcl_interfaces/Parameter`` message for ``name`` = ``value`` (type inferred or forced)."""
    if type_ is None:
        param_type = Parameter.Type.from_parameter_value(value)
    else:
        param_type = Parameter.Type(TYPE_NAMES[type_])
    return Parameter(name, param_type, value).to_parameter_msg()


class ParamClient:
    """Blocking list/get/set/describe of one target node's parameters.

    ``node``: the caller's node, used to create the service clients; ``target``: the target
    node's name, fully qualified (``/ns/name``) or relative to the root (``pendubot_sim`` ->
    ``/pendubot_sim``); ``timeout``: seconds to wait for the services to appear and for
    each answer.
    """

    def __init__(self, node: Node, target: str, *, timeout: float = 5.0) -> None:
        self.node = node
        self.target = target if target.startswith('/') else '/' + target
        self.timeout = timeout
        self._list = node.create_client(ListParameters, f'{self.target}/list_parameters')
        self._get = node.create_client(GetParameters, f'{self.target}/get_parameters')
        self._set = node.create_client(SetParameters, f'{self.target}/set_parameters')
        self._describe = node.create_client(
            DescribeParameters, f'{self.target}/describe_parameters'
        )
        self._executor: SingleThreadedExecutor | None = None
        if node.executor is None:
            self._executor = SingleThreadedExecutor(context=node.context)
            self._executor.add_node(node)

    def destroy(self) -> None:
        """Destroy the service clients (and the private executor, if one was made)."""
        for client in (self._list, self._get, self._set, self._describe):
            self.node.destroy_client(client)
        if self._executor is not None:
            self._executor.remove_node(self.node)
            self._executor.shutdown()
            self._executor = None

    def wait_for_node(self, timeout: float | None = None) -> None:
        """Return once the target's parameter services are up; ``NodeNotFoundError`` if not."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        clients = (self._list, self._get, self._set, self._describe)
        while not all(client.service_is_ready() for client in clients):
            if time.monotonic() >= deadline or not self.node.context.ok():
                raise NodeNotFoundError(
                    f'node {self.target} not found: its parameter services did not appear '
                    f'within {self.timeout if timeout is None else timeout:g} s '
                    f'(is it running, on this ROS_DOMAIN_ID and namespace?)'
                )
            time.sleep(0.02)  # discovery runs in the middleware's threads

    def _call(self, client, request) -> Any:
        self.wait_for_node()
        future = client.call_async(request)
        if self._executor is not None:
            self._executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        else:
            self._wait(future)
        if not future.done():
            client.remove_pending_request(future)
            raise NoAnswerError(
                f'node {self.target} did not answer {client.srv_name} within {self.timeout:g} s'
            )
        return future.result()

    def _wait(self, future: Future) -> None:
        answered = threading.Event()
        future.add_done_callback(lambda _: answered.set())
        answered.wait(self.timeout)

    def list(self, prefixes: Sequence[str] = (), depth: int = 0) -> list[str]:
        """Sorted names of the target's parameters (under ``prefixes``; ``depth`` 0 = all)."""
        request = ListParameters.Request(prefixes=list(prefixes), depth=depth)
        return sorted(self._call(self._list, request).result.names)

    def get_many(self, names: Sequence[str]) -> dict[str, Any]:
        """Values of ``names`` as Python values; ``ParameterNotSetError`` if one is missing."""
        response = self._call(self._get, GetParameters.Request(names=list(names)))
        values = list(response.values)
        if len(values) != len(names):  # undeclared names make the whole answer empty
            raise ParameterNotSetError(
                f'parameter(s) {", ".join(names)} not all declared on node {self.target}'
            )
        result = {}
        for name, value in zip(names, values, strict=True):
            if value.type == ParameterType.PARAMETER_NOT_SET:
                raise ParameterNotSetError(f'parameter {name} is not set on node {self.target}')
            result[name] = parameter_value_to_python(value)
        return result

    def get(self, name: str) -> Any:
        """Value of parameter ``name`` (bool, int, float, str, bytes or list)."""
        return self.get_many([name])[name]

    def set(self, name: str, value: Any, type_: str | None = None) -> SetParametersResult:
        """Ask the target to set ``name`` to ``value`` and return its verdict.

        ``type_`` (one of ``TYPE_NAMES``) forces the parameter type; by default it follows the
        Python type of ``value``. A refusal is ``successful=False`` with the node's ``reason``.
        """
        request = SetParameters.Request(parameters=[to_parameter_value(name, value, type_)])
        results = self._call(self._set, request).results
        if len(results) != 1:
            raise ParamClientError(f'node {self.target} answered {len(results)} results, not 1')
        return results[0]

    def describe(self, name: str) -> ParameterDescriptor:
        """Descriptor of parameter ``name``; ``ParameterNotSetError`` if it is not declared."""
        descriptors = self._call(
            self._describe, DescribeParameters.Request(names=[name])
        ).descriptors
        if len(descriptors) != 1:
            raise ParameterNotSetError(f'parameter {name} is not declared on node {self.target}')
        return descriptors[0]
