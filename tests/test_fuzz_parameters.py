"""Fuzzing the nodes' parameter handling in-process: a refusal changes nothing, says why.

Each node is built in this process on an rclpy Context of its own. Generated parameter
batches go (a) straight to the ParameterBank's on-set callback and (b) through
``set_parameters_atomically`` / ``set_parameters``, the calls behind the parameter services
(with the ``ParameterNotDeclaredException`` the service turns into a refusal). An oracle
built from the ParamSpecs says which batches must pass.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import pytest
from rclpy.context import Context
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter

from pendubot_controller import controller_node
from pendubot_controller.controller_node import PendubotController
from pendubot_msgs_py.node_params import ParamSpec
from pendubot_observer import observer_node
from pendubot_observer.observer_node import PendubotObserver
from pendubot_sim import sim_node
from pendubot_sim.sim_node import PendubotSim

from testkit.inprocess import fresh, rclpy_context

pytestmark = pytest.mark.graph

FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
NODES = {
    'sim': (PendubotSim, sim_node.PARAMETERS, None),
    'observer': (PendubotObserver, observer_node.PARAMETERS, None),
    'controller': (PendubotController, controller_node.PARAMETERS,
                   controller_node.validate_settings),
}


def node_state(node: Node) -> tuple:
    """What a parameter change could alter in a node, beyond its parameter values."""
    if isinstance(node, PendubotSim):
        return (node.plant.params, node.plant.hidden_torque, node.encoders.counts_per_rev,
                node._dt_ns())
    if isinstance(node, PendubotObserver):
        return (node.observer.epsilon, node.observer.max_gap)
    return (node.supervisor.settings, type(node.supervisor.law), node.supervisor.gains)


def values_for(spec: ParamSpec) -> st.SearchStrategy:
    """Values near and across a parameter's constraints, of every parameter type."""
    own: list[st.SearchStrategy] = []
    if spec.float_range:
        lo, hi = spec.float_range
        own += [st.floats(lo, hi), st.sampled_from([lo, hi, spec.default]),
                st.floats(lo - 1.0, hi + 1.0)]
    if spec.int_range:
        lo, hi = spec.int_range
        own += [st.integers(lo, hi), st.sampled_from([lo - 1, lo, hi, hi + 1])]
    if spec.choices:
        own += [st.sampled_from(spec.choices)]
    return st.one_of(*own, anything)


anything = st.one_of(
    st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=True),
    st.text(max_size=12), st.lists(st.floats(allow_nan=True), min_size=1, max_size=3),
    st.lists(st.integers(-5, 5), min_size=1, max_size=3),
    st.lists(st.text(max_size=3), min_size=1, max_size=3),
    st.lists(st.booleans(), min_size=1, max_size=3))


def batches(specs: list[ParamSpec]) -> st.SearchStrategy[list[tuple[str, object]]]:
    by_name = {s.name: s for s in specs}
    extra = st.tuples(st.sampled_from(['use_sim_time', 'start_type_description_service',
                                       'no_such_parameter']), anything)
    one = st.one_of(st.sampled_from(sorted(by_name)).flatmap(
        lambda n: st.tuples(st.just(n), values_for(by_name[n]))), extra)
    return st.lists(one, min_size=1, max_size=3)


def expected_ok(specs: list[ParamSpec], validate: Callable | None, current: dict,
                batch: list[tuple[str, object]], callback_only: bool = False) -> bool:
    """Oracle: every value fits its spec exactly (type, finite, range, choice, writable).

    callback_only: the on-set callback alone, without ROS's type check before it
    (use_sim_time is then compared by value only).
    """
    by_name = {s.name: s for s in specs}
    candidate = dict(current)
    for name, value in batch:
        if name == 'use_sim_time':
            if value != False if callback_only else value is not False:  # noqa: E712
                return False  # fixed at start-up (and a bool)
            continue
        spec = by_name.get(name)
        if spec is None or spec.read_only or type(value) is not type(spec.default):
            return False
        if isinstance(value, float) and not math.isfinite(value):
            return False
        bounds = spec.float_range or spec.int_range
        if bounds and not bounds[0] <= value <= bounds[1]:
            return False
        if spec.choices and value not in spec.choices:
            return False
        candidate[name] = value
    if validate is not None:
        try:
            validate(candidate)
        except ValueError:
            return False
    return True


@pytest.fixture(scope='module')
def context() -> Iterator[Context]:
    with rclpy_context() as ctx:
        yield ctx


def all_values(node: Node) -> dict:
    return {name: p.value for name, p in node._parameters.items()}


@pytest.mark.parametrize('which', sorted(NODES))
@FUZZ
@given(data=st.data())
def test_on_set_callback_refuses_with_a_reason_and_never_raises(
        context: Context, which: str, data: st.DataObject) -> None:
    kind, specs, validate = NODES[which]
    batch = data.draw(batches(specs))
    with fresh(kind, context, 'fuzz_parameters') as node:
        before = (dict(node.ros_params.values), all_values(node), node_state(node))
        result = node.ros_params._on_set([Parameter(n, value=v) for n, v in batch])
        # The callback alone sees no ROS type check: an int for a float is coerced, and
        # an unknown name is left to ROS; otherwise it must agree with the oracle.
        coerced = [(n, float(v) if isinstance(v, int) and not isinstance(v, bool)
                    and n in node.ros_params.values
                    and isinstance(node.ros_params.values[n], float) else v)
                   for n, v in batch if n in node.ros_params.values or n == 'use_sim_time']
        assert result.successful == expected_ok(specs, validate, node.ros_params.values, coerced,
                                                callback_only=True)
        if not result.successful:
            assert result.reason
        assert (dict(node.ros_params.values), all_values(node), node_state(node)) == before, \
            'the on-set callback changed something'


@pytest.mark.parametrize('which', sorted(NODES))
@FUZZ
@given(data=st.data())
def test_setting_parameters_changes_all_or_nothing(context: Context, which: str,
                                                   data: st.DataObject) -> None:
    kind, specs, validate = NODES[which]
    batch = data.draw(batches(specs))
    params = [Parameter(n, value=v) for n, v in batch]
    with fresh(kind, context, 'fuzz_parameters') as node:
        before = (dict(node.ros_params.values), all_values(node), node_state(node))
        ok = expected_ok(specs, validate, node.ros_params.values, batch)
        try:
            result = node.set_parameters_atomically(params)
        except ParameterNotDeclaredException:
            assert any(n == 'no_such_parameter' for n, _ in batch)
            result = None
        if result is None or not result.successful:
            assert not ok, f'refused a valid batch {batch}: {result}'
            assert result is None or result.reason
            assert (dict(node.ros_params.values), all_values(node), node_state(node)) == before
            return
        assert ok, f'accepted {batch}'
        final = dict(batch)
        for name, value in final.items():
            assert node.get_parameter(name).value == value
            if name in node.ros_params.values:
                assert node.ros_params[name] == value
        if isinstance(node, PendubotController):
            for name, value in final.items():
                if name in controller_node.SETTING_NAMES:
                    assert getattr(node.supervisor.settings, name) == value
        elif isinstance(node, PendubotObserver):
            assert node.observer.epsilon == node.ros_params['epsilon']
            assert node.observer.max_gap == node.ros_params['max_gap']
        else:
            assert node.plant.params.voltage_limit == node.ros_params['voltage_limit']
            assert node.plant.hidden_torque == node.ros_params['hidden_torque']
            assert node.encoders.counts_per_rev == node.ros_params['encoder_counts_per_rev']


@pytest.mark.parametrize('which', sorted(NODES))
@FUZZ
@given(data=st.data())
def test_a_sequence_of_changes_keeps_the_node_consistent(context: Context, which: str,
                                                         data: st.DataObject) -> None:
    """Many single changes in a row, as a parameter service sees them, one per request."""
    kind, specs, validate = NODES[which]
    with fresh(kind, context, 'fuzz_parameters') as node:
        for _ in range(data.draw(st.integers(1, 12))):
            name, value = data.draw(batches(specs))[0]
            ok = expected_ok(specs, validate, node.ros_params.values, [(name, value)])
            before = (dict(node.ros_params.values), node_state(node))
            try:
                [result] = node.set_parameters([Parameter(name, value=value)])
            except ParameterNotDeclaredException:
                assert name == 'no_such_parameter'
                continue
            assert result.successful == ok, (name, value, result.reason)
            if not result.successful:
                assert result.reason
                assert (dict(node.ros_params.values), node_state(node)) == before
        for name, value in node.ros_params.values.items():
            assert node.get_parameter(name).value == value
