"""Test-session set-up shared by every test module.

Each test session runs on a ROS domain of its own and discovers only on this machine, so
concurrent sessions and graphs started by hand never see each other. Child processes
inherit the environment. Every process group a test started through `process_guard.spawn`
is stopped after the test, and the session fails if a process of the project that it
started is still running at its end (`process_guard`).
"""

import os

import process_guard
import pytest

from pendubot_lab.rig.isolation import claim_free_domain_id


def pytest_configure(config: pytest.Config) -> None:
    """Claim a free domain id (held until the session ends) before any test starts rclpy,
    and mark the session's processes."""
    os.environ['ROS_DOMAIN_ID'] = str(claim_free_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not config.pluginmanager.is_registered(process_guard):
        config.pluginmanager.register(process_guard, 'process_guard')


@pytest.fixture(autouse=True)
def _stop_spawned_processes():
    """After each test, stop the process groups it started with `process_guard.spawn`
    (those of wider-scoped fixtures, started before it, stay)."""
    since = process_guard.spawned_count()
    yield
    process_guard.stop_spawned(since)
