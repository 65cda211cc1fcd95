"""Test-session set-up shared by every test module.

Each test session runs on a ROS domain of its own and discovers only on this machine, so
concurrent sessions and graphs started by hand never see each other. Child processes
inherit the environment.
"""

import os

from pendubot_lab.isolation import claim_free_domain_id


def pytest_configure(config) -> None:
    """Claim a free domain id (held until the session ends) before any test starts rclpy."""
    os.environ['ROS_DOMAIN_ID'] = str(claim_free_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
