"""Keep concurrent graphs on one machine from seeing each other.

Two measures, meant to be used together:

* ``localhost_only_env`` returns an environment in which ROS 2 discovers only on this
  machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and, optionally, on one domain.
* ``claim_free_domain_id`` picks a ``ROS_DOMAIN_ID`` no other cooperating process on this
  machine holds, by taking an exclusive ``fcntl`` lock on ``/tmp/pendubot-domain-ids/<id>.lock``.
  The lock lives as long as the process (or until ``release_domain_id``); the kernel drops
  it when the process dies, so a crashed run never leaks an id.
"""

from collections.abc import Mapping
import fcntl
import os
from pathlib import Path
from typing import IO

#: Directory of the lock files, shared by every user of the machine.
LOCK_DIR = Path('/tmp/pendubot-domain-ids')
#: Domain ids handed out (inclusive); 0 is the ROS default and stays free for interactive use.
DOMAIN_ID_RANGE = (1, 100)
#: ``ROS_DOMAIN_ID`` values a rig may use (inclusive; the highest whose DDS ports are valid).
ROS_DOMAIN_ID_RANGE = (0, 232)

_claimed: dict[str, tuple[int, IO[bytes]]] = {}


def localhost_only_env(
    domain_id: int | None = None, base: Mapping[str, str] | None = None
) -> dict[str, str]:
    """Return a copy of ``base`` (default ``os.environ``) for a graph local to this machine.

    Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the variable is already set, and
    ``ROS_DOMAIN_ID=domain_id`` when ``domain_id`` is given (within `ROS_DOMAIN_ID_RANGE`,
    else ``ValueError``).
    """
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        low, high = ROS_DOMAIN_ID_RANGE
        if not low <= domain_id <= high:
            raise ValueError(f'ROS domain id must be in {low}..{high}, got {domain_id}')
        env['ROS_DOMAIN_ID'] = str(domain_id)
    return env


def _open_lock_file(path: Path) -> IO[bytes]:
    """Open (creating if needed) a lock file; ``flock`` needs no write access."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:  # created by another user
        fd = os.open(path, os.O_RDONLY)
    return os.fdopen(fd, 'rb')


def claim_free_domain_id(lock_dir: Path | str = LOCK_DIR) -> int:
    """Return a ROS domain id in ``DOMAIN_ID_RANGE`` that no other process holds.

    The first free id (lowest first) is locked for the life of this process. Calling again
    in the same process returns the same id. Raises ``RuntimeError`` when all are taken.
    """
    lock_dir = Path(lock_dir)
    key = str(lock_dir.resolve())
    if key in _claimed:
        return _claimed[key][0]
    lock_dir.mkdir(parents=True, exist_ok=True)
    try:
        lock_dir.chmod(0o1777)  # shared by all users, sticky like /tmp itself
    except PermissionError:
        pass
    low, high = DOMAIN_ID_RANGE
    for domain_id in range(low, high + 1):
        lock_file = _open_lock_file(lock_dir / f'{domain_id}.lock')
        try:
            fcntl.flock(lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock_file.close()
            continue
        _claimed[key] = (domain_id, lock_file)
        return domain_id
    raise RuntimeError(f'every ROS domain id in {low}..{high} is held by another process')


def release_domain_id(lock_dir: Path | str = LOCK_DIR) -> None:
    """Give back the id ``claim_free_domain_id`` claimed under ``lock_dir`` (no-op if none)."""
    claim = _claimed.pop(str(Path(lock_dir).resolve()), None)
    if claim is not None:
        claim[1].close()
