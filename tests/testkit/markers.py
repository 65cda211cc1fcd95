"""The test markers, and the check that a test marked ``unit`` is one.

Every test is exactly one of

- ``unit``: runs in the test process alone: no subprocess (no node, tool or process pool)
  and no ROS context (no DDS participant, so no ROS graph);
- ``graph``: starts ROS nodes or other processes: a graph, the lab's tools, a process pool,
  or nodes on an rclpy context of the test process;

and ``slow`` too where it takes more than about 30 s on a 2-core machine. A module or test
that starts processes or ROS says ``graph`` (``pytestmark`` for a module, a test of the other
kind in it its own mark: the closest mark wins); every test not marked ``graph`` is a
``unit`` test, and that claim is checked: as a pytest plugin (conftest.py registers it), this
makes process creation (``subprocess``, ``os.fork``, ``os.posix_spawn``, multiprocessing's
``fork_exec``) and ``rclpy`` context initialisation raise `NotUnitError` while a ``unit``
test (its set-up, call and tear-down) runs; a test that catches that error fails all the
same. Marks of both kinds on one level are a collection error.
"""

from __future__ import annotations

import _posixsubprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager
import os
import subprocess

import pytest
import rclpy.context

#: The kinds of test, one of which each test is marked.
KINDS = ('unit', 'graph')
#: What a ``unit`` test may not do: (object, attribute, what it does).
FORBIDDEN = (
    (subprocess.Popen, '_execute_child', 'started a subprocess'),
    (_posixsubprocess, 'fork_exec', 'started a process'),
    (os, 'fork', 'forked'),
    (os, 'forkpty', 'forked'),
    (os, 'posix_spawn', 'spawned a process'),
    (os, 'posix_spawnp', 'spawned a process'),
    (os, 'system', 'ran a shell command'),
    (rclpy.context.Context, 'init', 'initialised an rclpy context (joined a ROS graph)'),
)
_SEEN = pytest.StashKey[list[str]]()


class NotUnitError(RuntimeError):
    """A test marked ``unit`` did what only a ``graph`` test may."""


def kind_of(item: pytest.Item) -> str | None:
    """``unit`` or ``graph``: the closest of the two marks of ``item`` (None if neither)."""
    for mark in item.iter_markers():
        if mark.name in KINDS:
            return mark.name
    return None


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``unit`` every test marked neither kind; refuse one marked both on one level."""
    bad = []
    for item in items:
        if any(len({m.name for m in node.own_markers} & set(KINDS)) > 1
               for node in item.listchain()):
            bad.append(item.nodeid)
        elif kind_of(item) is None:
            item.add_marker(pytest.mark.unit)
    if bad:
        raise pytest.UsageError('marked both unit and graph (tests/testkit/markers.py): '
                                + ', '.join(bad))


def _refusal(item: pytest.Item, what: str) -> Callable[..., object]:
    def refuse(*_args: object, **_kwargs: object) -> object:
        message = f'{item.nodeid} is marked unit but {what}: mark it graph'
        item.stash[_SEEN].append(message)
        raise NotUnitError(message)

    return refuse


@contextmanager
def unit_guard(item: pytest.Item) -> Iterator[None]:
    """While inside, the `FORBIDDEN` calls raise `NotUnitError` (and are noted on ``item``)."""
    with pytest.MonkeyPatch.context() as patch:
        for owner, name, what in FORBIDDEN:
            if hasattr(owner, name):
                patch.setattr(owner, name, _refusal(item, what))
        yield


def _guarded(item: pytest.Item) -> Iterator[None]:
    if kind_of(item) != 'unit':
        return (yield)
    item.stash[_SEEN] = []
    with unit_guard(item):
        result = yield
    if item.stash[_SEEN]:
        raise NotUnitError(item.stash[_SEEN][0])
    return result


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    return (yield from _guarded(item))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    return (yield from _guarded(item))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item) -> Iterator[None]:
    return (yield from _guarded(item))
