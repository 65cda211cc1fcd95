"""The lab's nodes built in the test process, unspun, for tests that call their handlers."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter


@contextmanager
def rclpy_context() -> Iterator[Context]:
    """An initialised rclpy Context of its own, shut down on leaving."""
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


@contextmanager
def fresh(kind: type[Node], context: Context, namespace: str, **params: object) -> Iterator:
    """A new node of ``kind`` (no parameter services), destroyed on leaving.

    For one hypothesis example each: hypothesis reuses fixtures across examples.
    ``params`` are parameter overrides.
    """
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = kind(context=context, namespace=namespace, start_parameter_services=False,
                parameter_overrides=overrides)
    try:
        yield node
    finally:
        node.destroy_node()
