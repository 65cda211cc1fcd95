"""The recorder's DDS transport: UDP alone, on this machine only, and still discovered."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap

import pytest

from pendubot_lab.rig.dds_transport import (
    LOOPBACK_UDP_PROFILE,
    UDP_PROFILE,
    profile_file,
    udp_transport_env,
)

import testkit
from testkit.rig import domain_id


def test_localhost_runs_on_loopback_udp_with_the_same_reach(tmp_path: Path) -> None:
    env = udp_transport_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, tmp_path)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    profile = Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text()
    assert profile == LOOPBACK_UDP_PROFILE
    # what LOCALHOST does: the loopback interface, 127.0.0.1 as the only peer
    assert '<interfaceWhiteList><address>127.0.0.1</address>' in profile
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in profile
    assert 'SHM' not in profile


def test_subnet_or_unset_runs_on_udp(tmp_path: Path) -> None:
    for environ in ({}, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}):
        env = udp_transport_env(environ, tmp_path)
        assert set(env) == {'FASTRTPS_DEFAULT_PROFILES_FILE'}
        assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text() == UDP_PROFILE


def test_a_users_own_configuration_is_left_alone(tmp_path: Path) -> None:
    for environ in ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'},
                    {'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
                    {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
                    {'ROS_STATIC_PEERS': '192.168.0.7'},
                    {'ROS_LOCALHOST_ONLY': '1'},
                    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'},
                    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}):
        assert udp_transport_env(environ, tmp_path) == {}, environ


def test_the_profile_file_is_written_once_and_rewritten_if_changed(tmp_path: Path) -> None:
    path = profile_file(UDP_PROFILE, tmp_path)
    assert profile_file(UDP_PROFILE, tmp_path) == path
    path.write_text('damaged')
    assert profile_file(UDP_PROFILE, tmp_path).read_text() == UDP_PROFILE
    assert profile_file(LOOPBACK_UDP_PROFILE, tmp_path) != path
    assert [p.suffix for p in tmp_path.iterdir()] == ['.xml', '.xml']


SUBSCRIBER = textwrap.dedent("""
    import rclpy
    from std_msgs.msg import String
    from pendubot_lab.rig.dds_transport import use_udp_transport
    from testkit.waiting import wait_until
    use_udp_transport()
    rclpy.init()
    node = rclpy.create_node('udp_reader')
    got = []
    node.create_subscription(String, 'chatter', got.append, 10)
    wait_until(lambda: len(got) >= 5, 30, lambda: rclpy.spin_once(node, timeout_sec=0.1))
    with open('/proc/self/maps') as maps:
        shm = sorted({line.split('/dev/shm/')[1].strip() for line in maps
                      if '/dev/shm/fastrtps' in line})
    print(len(got), shm)
    node.destroy_node()
    rclpy.try_shutdown()
""")
PUBLISHER = textwrap.dedent("""
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('shm_writer')
    pub = node.create_publisher(String, 'chatter', 10)
    node.create_timer(0.05, lambda: pub.publish(String(data='hello')))
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
""")


@pytest.mark.graph
def test_a_udp_process_hears_a_localhost_graph_without_shared_memory() -> None:
    kit = str(Path(testkit.__file__).parents[1])  # the reader waits with the test kit
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain_id()),
               PYTHONPATH=os.pathsep.join(filter(None, [kit, os.environ.get('PYTHONPATH')])))
    publisher = subprocess.Popen([sys.executable, '-c', PUBLISHER], env=env,
                                 start_new_session=True)
    try:
        reader = subprocess.run([sys.executable, '-c', SUBSCRIBER], env=env, timeout=60,
                                capture_output=True, text=True, check=True)
    finally:
        publisher.send_signal(signal.SIGINT)
        publisher.wait(timeout=20)
    count, shm = reader.stdout.split(' ', 1)
    assert int(count) >= 5, reader.stdout + reader.stderr
    assert shm.strip() == '[]', shm  # no shared-memory segment or port of Fast DDS mapped
