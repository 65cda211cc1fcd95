"""A recorder's DDS transport: UDP on this machine, never shared memory.

Fast DDS (``rmw_fastrtps_cpp``, the RMW of the pinned wheels) carries messages between the
processes of one machine through shared-memory ports. A process that stops taking messages
for longer than the transport's health-check timeout (1 s), as a recorder frozen or starved
of CPU does, gets its port marked broken by the processes writing to it, and Fast DDS 2.14
does not always mend it. In 4 runs with a 15 s freeze of the recorder, one recorder never
received again, one took 4 s and in one a loop topic never came back; over UDP all 4 took up
within 2 s (the recorder's status period). Over UDP a stalled reader loses only what
overflows its socket buffer, which the recorder counts, and takes up again as soon as it
runs.

`udp_transport_env` says how to run one process on UDP alone; `use_udp_transport` applies it
to this process, before ``rclpy.init``. ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` makes
``rmw_fastrtps`` add a shared-memory transport of its own, so there the profile does what
LOCALHOST does (loopback interface only, no multicast, 127.0.0.1 as the initial peer, up to
32 participants) and the range becomes ``SYSTEM_DEFAULT``: the process still discovers and
is discovered on this machine only.
"""

from __future__ import annotations

from collections.abc import Mapping
import hashlib
import os
from pathlib import Path
import tempfile

_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>{name}</transport_id>
      <type>UDPv4</type>{transport}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="{name}" is_default_profile="true">
    <rtps>{builtin}
      <userTransports><transport_id>{name}</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""
_LOOPBACK = '<locator><udpv4><address>127.0.0.1</address></udpv4></locator>'
#: The Fast DDS XML profile of a participant on UDP over the loopback interface only.
LOOPBACK_UDP_PROFILE = _PROFILE.format(
    name='pendubot_loopback_udp',
    transport="""
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>""",
    builtin=f"""
      <builtin>
        <metatrafficUnicastLocatorList>{_LOOPBACK}</metatrafficUnicastLocatorList>
        <initialPeersList>{_LOOPBACK}</initialPeersList>
      </builtin>""")
#: The same on every interface, discovery as Fast DDS's default (``SUBNET``).
UDP_PROFILE = _PROFILE.format(name='pendubot_udp', transport='', builtin='')
#: Variables through which a user configures Fast DDS; if any is set, it is left alone.
USER_CONFIG_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                         'ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY')


def profile_file(profile: str, directory: Path | None = None) -> Path:
    """The file holding ``profile`` (XML text), written once under ``directory`` (default: a
    ``pendubot-fastdds-<uid>`` folder in the temporary directory), named by its hash."""
    directory = directory or Path(tempfile.gettempdir()) / f'pendubot-fastdds-{os.getuid()}'
    path = directory / f'{hashlib.sha256(profile.encode()).hexdigest()[:16]}.xml'
    if not path.is_file() or path.read_text() != profile:
        directory.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f'.{os.getpid()}.part')
        partial.write_text(profile)
        partial.replace(path)
    return path


def udp_transport_env(environ: Mapping[str, str],
                      directory: Path | None = None) -> dict[str, str]:
    """The variables to set for a process with environment ``environ`` to use UDP alone
    (empty: leave it as it is: another RMW than Fast DDS, the user's own Fast DDS profile or
    peers, or a discovery range of ``OFF`` or ``SYSTEM_DEFAULT``)."""
    rmw = environ.get('RMW_IMPLEMENTATION', '')
    if rmw not in ('', 'rmw_fastrtps_cpp') or any(environ.get(v) for v in USER_CONFIG_VARIABLES):
        return {}
    scope = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') or 'SUBNET'
    if scope == 'LOCALHOST':
        return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile_file(LOOPBACK_UDP_PROFILE,
                                                                   directory)),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
    if scope == 'SUBNET':
        return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile_file(UDP_PROFILE, directory))}
    return {}


def use_udp_transport() -> dict[str, str]:
    """Make this process's DDS participants use UDP alone (call before ``rclpy.init``);
    returns the variables it set."""
    changes = udp_transport_env(os.environ)
    os.environ.update(changes)
    return changes
