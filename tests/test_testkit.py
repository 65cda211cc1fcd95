"""The test kit (tests/testkit): its waits, the check of the ``unit`` marker, and the rule that
the test modules share code through the kit only."""

from __future__ import annotations

import ast
import io
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest
from rclpy.context import Context

from pendubot_lab.rig.launcher import GraphOptions

from testkit import markers
from testkit.graph import GraphRun
from testkit.waiting import after, read_until, wait_until

TESTS = Path(__file__).resolve().parent
KIT = TESTS / 'testkit'


def imported_names(path: Path) -> set[str]:
    """Top-level names of every module the file at ``path`` imports (at any depth)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split('.')[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def test_no_test_module_imports_another_and_the_kit_imports_none() -> None:
    test_modules = {p.stem for p in TESTS.glob('test_*.py')}
    for path in sorted([*TESTS.glob('*.py'), *KIT.glob('*.py')]):
        crossing = imported_names(path) & test_modules
        assert not crossing, f'{path.relative_to(TESTS)} imports {sorted(crossing)}: ' \
            'shared code belongs in tests/testkit'


def test_tests_holds_test_modules_conftest_the_kit_and_test_input_only() -> None:
    loose = sorted(p.name for p in TESTS.glob('*.py')
                   if p.name != 'conftest.py' and not p.name.startswith('test_'))
    assert not loose, f'helpers outside tests/testkit: {loose}'
    assert not [p.name for p in KIT.glob('test_*.py')], 'a test module inside the kit'


def test_no_test_module_keeps_a_deadline_loop_of_its_own() -> None:
    for path in sorted(TESTS.glob('test_*.py')):
        own = [node.lineno for node in ast.walk(ast.parse(path.read_text(), str(path)))
               if isinstance(node, ast.Assign) and 'deadline' in ast.unparse(node.targets[0])
               and 'monotonic' in ast.unparse(node.value)]
        assert not own, f'{path.name}:{own}: wait with testkit.waiting.wait_until'


def test_wait_until_holds_at_once_or_after_steps_and_times_out_false() -> None:
    calls = []
    assert wait_until(lambda: True, 0.0, lambda: calls.append(1))
    assert calls == []
    looks = iter([False, False, True])
    assert wait_until(lambda: next(looks), 60.0, lambda: calls.append(1))
    assert calls == [1, 1]
    t0 = time.monotonic()
    assert not wait_until(lambda: False, 0.2)
    assert time.monotonic() - t0 >= 0.2


def test_wait_until_counts_a_success_that_comes_with_the_budget_spent() -> None:
    looks = iter([False, True])
    assert wait_until(lambda: next(looks), 0.0)  # looked once more at the end


def test_after_holds_once_its_seconds_have_passed() -> None:
    done = after(0.1)
    assert not done()
    time.sleep(0.1)
    assert done()


class Output:
    """A stand-in for a process whose output is the given text."""

    def __init__(self, text: str) -> None:
        self.stdout = io.StringIO(text)


def test_read_until_returns_the_lines_up_to_the_match_by_pattern_or_predicate() -> None:
    proc = Output('starting\nstarted sim (pid 7)\nt= 1.0 s\nt= 2.0 s\n')
    assert read_until(proc, r'started ', 5) == ['starting\n', 'started sim (pid 7)\n']
    assert read_until(proc, lambda line: '2.0' in line, 5) == ['t= 1.0 s\n', 't= 2.0 s\n']
    with pytest.raises(AssertionError, match='output ended before a line matching'):
        read_until(proc, 'never', 5)


class FakeItem:
    """What `markers.unit_guard` needs of a test item."""

    nodeid = 'tests/test_example.py::test_mis_marked'

    def __init__(self) -> None:
        self.stash = pytest.Stash()
        self.stash[markers._SEEN] = []


@pytest.mark.parametrize('start', [
    lambda: subprocess.run([sys.executable, '-c', 'pass'], check=True),
    lambda: Context().init(),
], ids=['subprocess', 'rclpy context'])
def test_a_unit_test_that_starts_a_process_or_ros_fails_loudly(start) -> None:
    item = FakeItem()
    with markers.unit_guard(item), pytest.raises(markers.NotUnitError,
                                                  match='is marked unit but .*: mark it graph'):
        start()
    assert len(item.stash[markers._SEEN]) == 1  # noted, so catching the error does not hide it


def test_every_collected_test_is_unit_or_graph(request: pytest.FixtureRequest) -> None:
    kinds = {item.nodeid: markers.kind_of(item) for item in request.session.items}
    assert set(kinds.values()) <= set(markers.KINDS) and None not in kinds.values()
    assert kinds[request.node.nodeid] == 'unit'


def shared_memory_maps(pid: int) -> set[str]:
    """The Fast DDS shared-memory segments and ports process ``pid`` maps."""
    with open(f'/proc/{pid}/maps') as f:
        return {line.split()[-1] for line in f if '/dev/shm/fastrtps' in line}


@pytest.mark.graph
def test_a_graph_probe_reads_over_udp_alone_and_the_nodes_keep_shared_memory() -> None:
    before = shared_memory_maps(os.getpid())
    with GraphRun(GraphOptions(clock='lockstep')) as run:
        run.run_for(1.0, timeout=60)
        probe = shared_memory_maps(os.getpid()) - before
        nodes = {node: shared_memory_maps(pid) for node, pid in run.graph.pids().items()}
    assert run.sim_time() >= 1.0
    assert not probe, f'the probe reads through shared memory: {sorted(probe)}'
    assert all(nodes.values()), f'a node maps no shared memory: {nodes}'
