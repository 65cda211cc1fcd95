"""Reading parameter values by their type: ParameterBank's accessors (on a node, so on an
rclpy context: ``graph``) and param_spec's."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from pendubot_model import param_spec
from pendubot_msgs_py.node_params import ParameterBank, ParamSpec

SPECS = [
    ParamSpec('gain', 1.5, 'a float', float_range=(0.0, 10.0)),
    ParamSpec('count', 3, 'an integer', int_range=(0, 100)),
    ParamSpec('mode', 'fast', 'a string', choices=('fast', 'slow')),
    ParamSpec('enabled', True, 'a bool'),
    ParamSpec('weights', (1.0, 2.0), 'a double array', float_range=(0.0, 5.0)),
]


@pytest.fixture
def node() -> Iterator[Node]:
    context = Context()
    rclpy.init(context=context)
    overrides = [Parameter('gain', value=2.5), Parameter('mode', value='slow')]
    node = Node('test_node_params', context=context, start_parameter_services=False,
                parameter_overrides=overrides)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.graph  # an rclpy context
def test_each_accessor_returns_its_type(node: Node) -> None:
    bank = ParameterBank(node, SPECS)
    gain = bank.number('gain')
    assert gain == 2.5 and type(gain) is float
    assert bank.integer('count') == 3
    assert bank.text('mode') == 'slow'
    assert bank.flag('enabled') is True
    assert bank.floats('weights') == (1.0, 2.0)
    assert bank['gain'] is gain


@pytest.mark.graph
@pytest.mark.parametrize(('read', 'name'), [
    ('number', 'count'), ('number', 'mode'), ('integer', 'gain'), ('integer', 'enabled'),
    ('text', 'gain'), ('flag', 'count'), ('floats', 'gain'), ('number', 'weights')])
def test_a_parameter_of_another_type_is_refused_by_name(node: Node, read: str,
                                                        name: str) -> None:
    bank = ParameterBank(node, SPECS)
    before = dict(bank.values)
    with pytest.raises(TypeError, match=f'^{name} is an? '):
        getattr(bank, read)(name)
    assert bank.values == before


def test_the_mapping_readers_check_element_types_too() -> None:
    assert param_spec.floats({'w': (0.5,)}, 'w') == (0.5,)
    with pytest.raises(TypeError, match='w is a double-array'):
        param_spec.floats({'w': (1, 2)}, 'w')
    with pytest.raises(TypeError, match='n is an integer'):
        param_spec.integer({'n': False}, 'n')
    with pytest.raises(KeyError):
        param_spec.number({}, 'missing')


@pytest.mark.parametrize(('default', 'bounds'), [
    (1, {'float_range': (0.0, 1.0)}), (1.0, {'int_range': (0, 1)}),
    ('a', {'int_range': (0, 1)}), (1, {'choices': ('a', 'b')})])
def test_a_range_or_choices_must_fit_the_default_type(default: object,
                                                      bounds: dict[str, object]) -> None:
    with pytest.raises(TypeError, match='needs a default of type'):
        ParamSpec('p', default, 'mismatched', **bounds)
