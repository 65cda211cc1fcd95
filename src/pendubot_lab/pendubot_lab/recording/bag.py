"""The rosbag2 side of a recording: schemas, type hashes, QoS text, bag directory layout.

A recording is a rosbag2 bag directory as ``ros2 bag record -s mcap`` writes it on Jazzy:
``<dir>/metadata.yaml`` (format version 9) next to ``<dir>/<dir name>_0.mcap``. Each MCAP
channel carries the metadata ``offered_qos_profiles`` (the QoS of the topic's publishers as
YAML text) and ``topic_type_hash`` (the type's ``RIHS01_...`` hash); a metadata record named
``rosbag2`` holds ``ROS_DISTRO``. A single ``.mcap`` file (the earlier layout) is a
recording too: `recording_files` gives the MCAP files of either.

Message definitions: `message_definition` is the ``ros2msg`` schema text of a type, the
installed ``.msg`` text with its dependencies appended, as ``ros2 bag`` writes it; the live
view advertises the same text.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import functools
import importlib.util
import json
import os
from pathlib import Path
import re
import sys
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import QoSProfile
import yaml

#: rosbag2 metadata format version of Jazzy.
BAG_VERSION = 9
#: ROS distribution recorded when ``$ROS_DISTRO`` is not set (the pinned wheels are Jazzy).
DEFAULT_ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_SEPARATOR = '=' * 80


def ros_distro() -> str:
    """The ROS distribution a recording names: ``$ROS_DISTRO``, else ``'jazzy'``."""
    return os.environ.get('ROS_DISTRO') or DEFAULT_ROS_DISTRO


# ------------------------------------------------------------------ message definitions
def type_name(msg_type: type) -> str:
    """ROS 2 type name of a message class, e.g. ``'sensor_msgs/msg/JointState'``."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _share_dirs(package: str) -> list[Path]:
    """Where ``share/<package>`` may be: the ament prefixes, the package's own prefix."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:  # <prefix>/lib/pythonX.Y/site-packages/<package>
        prefixes.append(Path(spec.origin).resolve().parents[4])
    return [prefix / 'share' / package for prefix in [*prefixes, Path(sys.prefix)]]


def _interface_file(name: str, suffix: str) -> Path:
    package, msg = name.split('/')[0], name.split('/')[-1]
    for share in _share_dirs(package):
        path = share / 'msg' / f'{msg}{suffix}'
        if path.is_file():
            return path
    raise FileNotFoundError(f'no {msg}{suffix} of {package} under {_share_dirs(package)}')


def msg_file_text(name: str) -> str:
    """Text of the installed ``.msg`` file of ``'pkg/msg/Type'`` or ``'pkg/Type'``."""
    return _interface_file(name, '.msg').read_text()


@functools.cache
def type_hash(name: str) -> str:
    """The ``RIHS01_<sha256 hex>`` type description hash of ``'pkg/msg/Type'``.

    Read from the type description (``share/<pkg>/msg/<Type>.json``) that rosidl installs
    with the interface; the same hash a Jazzy node announces for the type.
    """
    full = name if '/msg/' in name else name.replace('/', '/msg/', 1)
    hashes = json.loads(_interface_file(name, '.json').read_text())['type_hashes']
    return next(h['hash_string'] for h in hashes if h['type_name'] == full)


def _dependencies(package: str, text: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``'pkg/Type'``, in order."""
    found: list[str] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = re.sub(r'(<=\d+)?(\[[^\]]*\])?$', '', line.split()[0])
        field_type = re.sub(r'<=\d+$', '', field_type)
        if field_type in _PRIMITIVES:
            continue
        parts = field_type.split('/')
        dep = f'{parts[0]}/{parts[-1]}' if len(parts) > 1 else f'{package}/{field_type}'
        if dep not in found:
            found.append(dep)
    return found


@functools.cache
def message_definition(name: str) -> str:
    """The ``ros2msg`` schema text of ``name`` (``'pkg/msg/Type'``), as ``ros2 bag`` writes it.

    The type's own ``.msg`` text, then each dependency (depth first, each once) after a line
    of 80 ``=`` and a ``MSG: pkg/Type`` line.
    """
    seen: set[str] = set()

    def expand(type_: str) -> str:
        text = msg_file_text(type_)
        for dep in _dependencies(type_.split('/')[0], text):
            if dep not in seen:
                seen.add(dep)
                text += f'\n{_SEPARATOR}\nMSG: {dep}\n' + expand(dep)
        return text

    return expand(name)


# ---------------------------------------------------------------------------------- QoS
def _time(d: Duration) -> dict[str, int]:
    sec, nsec = divmod(d.nanoseconds, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_profiles_yaml(profiles: Iterable[QoSProfile]) -> str:
    """The ``offered_qos_profiles`` text of rosbag2 format 9: a YAML list of profiles.

    Policies by name in lower case (``keep_last``, ``reliable``, ``volatile``, ...), depth,
    and the durations as ``{sec, nsec}``.
    """
    items = [{'history': q.history.name.lower(), 'depth': int(q.depth),
              'reliability': q.reliability.name.lower(),
              'durability': q.durability.name.lower(),
              'deadline': _time(q.deadline), 'lifespan': _time(q.lifespan),
              'liveliness': q.liveliness.name.lower(),
              'liveliness_lease_duration': _time(q.liveliness_lease_duration),
              'avoid_ros_namespace_conventions': bool(q.avoid_ros_namespace_conventions)}
             for q in profiles]
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False) if items else ''


def channel_metadata(msg_type_name: str, profiles: Iterable[QoSProfile]) -> dict[str, str]:
    """The metadata of a recording's MCAP channel, as rosbag2's MCAP storage writes it."""
    return {'offered_qos_profiles': qos_profiles_yaml(profiles),
            'topic_type_hash': type_hash(msg_type_name)}


# ----------------------------------------------------------------------- bag directory
def bag_file_name(directory: str | Path) -> str:
    """Name of the (single) MCAP file of a bag directory: ``<dir name>_0.mcap``."""
    return f'{Path(directory).name}_0.mcap'


def metadata_yaml(file_name: str, topics: Sequence[Mapping[str, Any]],
                  start_ns: int, end_ns: int,
                  custom_data: Mapping[str, str] | None = None) -> str:
    """The text of a bag directory's ``metadata.yaml`` (format `BAG_VERSION`).

    topics: per topic ``name``, ``type``, ``offered_qos_profiles`` (text), ``type_hash`` and
    ``count``; start_ns/end_ns: first and last log time [ns] (0, 0 when empty).
    """
    count = sum(int(t['count']) for t in topics)
    duration = max(0, end_ns - start_ns)
    info = {
        'version': BAG_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t['name'], 'type': t['type'],
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t['offered_qos_profiles'],
                                'type_description_hash': t['type_hash']},
             'message_count': int(t['count'])} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start_ns},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': {str(k): str(v) for k, v in (custom_data or {}).items()},
        'ros_distro': ros_distro(),
    }
    return yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False,
                          default_flow_style=False)


def is_bag_directory(path: str | Path) -> bool:
    return Path(path).is_dir()


def recording_files(path: str | Path) -> list[Path]:
    """The MCAP files of a recording, in order: a ``.mcap`` file itself, or the files a bag
    directory's ``metadata.yaml`` lists (all ``*.mcap`` in it, by name, if it has none: its
    recorder was killed before writing it)."""
    path = Path(path)
    if not path.is_dir():
        if not path.exists():
            raise FileNotFoundError(f'no recording at {path}')
        return [path]
    meta = path / METADATA_FILE
    if meta.is_file():
        info = yaml.safe_load(meta.read_text()).get('rosbag2_bagfile_information', {})
        files = [path / name for name in info.get('relative_file_paths', [])]
        if files and all(f.is_file() for f in files):
            return files
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'{path} holds no .mcap file')
    return files


def csv_path_for(recording: str | Path) -> Path:
    """Where a recording's CSV export goes: ``run.mcap`` -> ``run.csv``, bag directory
    ``out/run`` -> ``out/run.csv`` (beside the directory, not inside it)."""
    recording = Path(recording)
    if recording.suffix == '.mcap' and not recording.is_dir():
        return recording.with_suffix('.csv')
    return recording.parent / f'{recording.name}.csv'
