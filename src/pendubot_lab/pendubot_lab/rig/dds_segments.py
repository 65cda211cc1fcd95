"""Fast DDS shared-memory segments: which a process owns, and removing those left behind.

Each Fast DDS participant on shared memory makes a segment ``/dev/shm/fastrtps_<id>`` and
holds an exclusive ``flock`` on its companion ``fastrtps_<id>_el`` while it lives. A process
killed with SIGKILL never removes them; the lock goes with it, and nothing else removes
the files (eProsima/Fast-DDS#5053, #5469), so they pile up in ``/dev/shm`` (64 MB in a
default Docker container). A starter notes what each node owns while it runs
(`owned_segments`, from ``/proc/locks``) and, when the node dies by a signal, removes
those of them that no process holds any more (`remove_orphaned`); a segment whose lock is
held is never touched. The same goes for a participant's port segments
(``fastrtps_port<N>``, locked by the participant that listens on the port).
"""

from __future__ import annotations

from collections.abc import Iterable
import fcntl
import os
from pathlib import Path

SHM = Path('/dev/shm')
PREFIX = 'fastrtps_'
LOCK_SUFFIX = '_el'


def _segment_locks(shm: Path) -> dict[tuple[int, int, int], str]:
    """(device major, minor, inode) of each segment's lock file -> the segment's name."""
    locks: dict[tuple[int, int, int], str] = {}
    try:
        entries = list(os.scandir(shm))
    except OSError:
        return locks
    for entry in entries:
        name = entry.name
        if name.startswith(PREFIX) and name.endswith(LOCK_SUFFIX):
            try:
                st = entry.stat(follow_symlinks=False)
            except OSError:
                continue
            key = (os.major(st.st_dev), os.minor(st.st_dev), st.st_ino)
            locks[key] = name[:-len(LOCK_SUFFIX)]
    return locks


def owned_segments(pid: int, shm: Path = SHM, proc_locks: Path = Path('/proc/locks')
                   ) -> set[str]:
    """Names of the segments (``fastrtps_<id>``) whose lock the process ``pid`` holds."""
    try:
        lines = proc_locks.read_text().splitlines()
    except OSError:
        return set()
    held: set[tuple[int, int, int]] = set()
    for line in lines:
        fields = line.split()
        # '8: FLOCK  ADVISORY  WRITE 32456 00:1c:60327 0 EOF': major and minor in hex, the
        # inode in decimal (a waiter's line has '->' after the number, and is skipped)
        if len(fields) >= 6 and fields[1] == 'FLOCK' and fields[4] == str(pid):
            try:
                major, minor, inode = fields[5].split(':')
                held.add((int(major, 16), int(minor, 16), int(inode)))
            except ValueError:
                continue
    locks = _segment_locks(shm)
    return {locks[key] for key in held if key in locks}


def is_orphaned(name: str, shm: Path = SHM) -> bool:
    """True if no process holds the lock of segment ``name`` (it is free to remove)."""
    try:
        fd = os.open(shm / (name + LOCK_SUFFIX), os.O_RDONLY)
    except OSError:
        return (shm / name).exists()  # a segment without its lock file: nobody's
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)  # also releases the lock it took
    return True


def remove_orphaned(names: Iterable[str], shm: Path = SHM) -> list[str]:
    """Remove each segment of ``names`` (and its lock file) that no process holds; the
    names removed, in order."""
    removed = []
    for name in names:
        if not name.startswith(PREFIX) or name.endswith(LOCK_SUFFIX) or '/' in name:
            continue
        if not is_orphaned(name, shm):
            continue
        gone = False
        for path in (shm / name, shm / (name + LOCK_SUFFIX)):
            try:
                path.unlink()
                gone = True
            except FileNotFoundError:
                continue
            except OSError:
                break
        if gone:
            removed.append(name)
    return removed


def segment_names(shm: Path = SHM) -> set[str]:
    """Every Fast DDS segment in ``shm`` now (participants' and ports')."""
    try:
        return {e.name for e in os.scandir(shm)
                if e.name.startswith(PREFIX) and not e.name.endswith(LOCK_SUFFIX)}
    except OSError:
        return set()
