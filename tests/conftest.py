"""Test-session set-up shared by every test module.

Each test session runs on a ROS domain of its own and discovers only on this machine, so
concurrent sessions and graphs started by hand never see each other. Child processes
inherit the environment. Every process group a test started through
`testkit.processes.spawn` is stopped after the test, and the session fails if a process of
the project that it started is still running at its end (`testkit.processes`). Every test is
marked ``unit`` or ``graph``, and a ``unit`` test that starts a process or an rclpy context
fails (`testkit.markers`). A session with graph tests has Fast DDS load the probes' UDP
profile before its first test (`testkit.graph.load_udp_profile`).
"""

import os

import pytest

from pendubot_lab.rig.isolation import claim_free_domain_id

from testkit import markers, processes
from testkit.graph import load_udp_profile


def pytest_configure(config: pytest.Config) -> None:
    """Claim a free domain id (held until the session ends) before any test starts rclpy,
    mark the session's processes and check the tests' markers."""
    os.environ['ROS_DOMAIN_ID'] = str(claim_free_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    for plugin, name in ((processes, 'testkit.processes'), (markers, 'testkit.markers')):
        if not config.pluginmanager.is_registered(plugin):
            config.pluginmanager.register(plugin, name)


def pytest_collection_finish(session: pytest.Session) -> None:
    """Before the first test of a session that runs graph tests: the probes' UDP profile."""
    if any(markers.kind_of(item) == 'graph' for item in session.items):
        load_udp_profile()


@pytest.fixture(autouse=True)
def _stop_spawned_processes():
    """After each test, stop the process groups it started with `testkit.processes.spawn`
    (those of wider-scoped fixtures, started before it, stay)."""
    since = processes.spawned_count()
    yield
    processes.stop_spawned(since)
