"""Calling the rig's services: the sim's ``reset`` and the controller's ``enable``.

`call_service` sends one request to ``<node>/<service>`` from the caller's node and waits for
the answer (spinning the node in a private executor), like `param_client.ParamClient`;
`reset` and `enable` name the two services (pendubot_msgs_py.names) and give back the
node's (success, message). `NodeNotFoundError` if the service does not appear,
`NoAnswerError` if it does not answer, within ``timeout``.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from pendubot_lab.rig.param_client import NoAnswerError, NodeNotFoundError
from pendubot_msgs_py.names import CONTROLLER_NODE, ENABLE_SERVICE, RESET_SERVICE, SIM_NODE


def service_name(target: str, service: str) -> str:
    """``/<target>/<name>`` of a node's private service ``~/<name>`` (``target`` a node
    name, fully qualified or relative to the root)."""
    target = target if target.startswith('/') else '/' + target
    return f'{target}/{service.removeprefix("~/")}'


def call_service(node: Node, srv_type: Any, name: str, request: Any, timeout: float) -> Any:
    """The answer of service ``name`` to ``request``, through ``node`` (not in an executor)."""
    client = node.create_client(srv_type, name)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() >= deadline:
                raise NodeNotFoundError(f'service {name} not found within {timeout:g} s (is '
                                        'the rig running, on this ROS_DOMAIN_ID and namespace?)')
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(),
                                                                    0.5))
        if not future.done():
            client.remove_pending_request(future)
            raise NoAnswerError(f'service {name} did not answer within {timeout:g} s')
        return future.result()
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_client(client)


def reset(node: Node, sim: str = SIM_NODE, timeout: float = 5.0) -> tuple[bool, str]:
    """Ask the sim ``sim`` to put the arm at rest in its initial state: (success, message)."""
    answer = call_service(node, Trigger, service_name(sim, RESET_SERVICE), Trigger.Request(),
                          timeout)
    return answer.success, answer.message


def enable(node: Node, on: bool, controller: str = CONTROLLER_NODE, timeout: float = 5.0
           ) -> tuple[bool, str]:
    """Switch the controller ``controller`` on (settle, then swing up) or off (0 V, idle):
    (success, message)."""
    answer = call_service(node, SetBool, service_name(controller, ENABLE_SERVICE),
                          SetBool.Request(data=bool(on)), timeout)
    return answer.success, answer.message
