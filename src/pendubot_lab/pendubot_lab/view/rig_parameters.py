"""The rig's parameters for the live view: ``<node>.<parameter>`` through the nodes' services."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from foxglove import Parameter, ParameterType
from rclpy.node import Node

from pendubot_lab.rig.param_client import ParamClient, ParamClientError
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

RIG_NODES = (SIM_NODE, OBSERVER_NODE, CONTROLLER_NODE)


def rig_prefix(namespace: str) -> str:
    """``''`` for the root namespace, else ``'/ns'``."""
    return '/' + namespace.strip('/') if namespace.strip('/') else ''


def to_foxglove(name: str, value: Any) -> Parameter:
    """A foxglove Parameter; floats keep their type (1.0 is not the integer 1)."""
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    return Parameter(name, value=value)


class RigParameters:
    """The three nodes' parameters as ``<node>.<parameter>``, through their parameter services.

    Blocking: call it from a thread other than the one spinning ``node``.
    """

    def __init__(self, node: Node, namespace: str, timeout: float = 3.0) -> None:
        prefix = rig_prefix(namespace)
        self.clients = {n: ParamClient(node, f'{prefix}/{n}', timeout=timeout)
                        for n in RIG_NODES}

    def get(self, names: Sequence[str] = ()) -> list[Parameter]:
        """The named parameters (every parameter of the reachable nodes if none is named)."""
        found: list[Parameter] = []
        for node, client in self.clients.items():
            wanted = [n.split('.', 1)[1] for n in names if n.startswith(node + '.')]
            if names and not wanted:
                continue
            try:
                values = client.get_many(wanted or client.list())
            except ParamClientError:  # node not running, or a name it does not declare
                values = self._one_by_one(client, wanted) if wanted else {}
            found += [to_foxglove(f'{node}.{k}', v) for k, v in values.items()]
        return found

    @staticmethod
    def _one_by_one(client: ParamClient, names: Sequence[str]) -> dict[str, Any]:
        values = {}
        for name in names:
            try:
                values[name] = client.get(name)
            except ParamClientError:
                pass
        return values

    def set(self, name: str, value: Any) -> str | None:
        """Set ``<node>.<parameter>`` = value through the node; None, or why it was refused."""
        node, _, param = name.partition('.')
        client = self.clients.get(node)
        if client is None or not param:
            return f'{name}: no such parameter (names are <node>.<parameter>, node one of ' \
                   f"{', '.join(RIG_NODES)})"
        try:
            current = client.get(param)
            if isinstance(current, float) and isinstance(value, int) \
                    and not isinstance(value, bool):
                value = float(value)  # a JSON number without a fraction
            result = client.set(param, value)
        except ParamClientError as err:
            return f'{name}: {err}'
        return None if result.successful else f'{name} = {value!r} refused: {result.reason}'
