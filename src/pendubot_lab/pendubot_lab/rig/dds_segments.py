"""Fast DDS shared-memory segments: which a process owns, and removing those left behind.

Each Fast DDS participant on shared memory makes a segment ``/dev/shm/fastrtps_<id>`` and
holds an exclusive ``flock`` on its companion ``fastrtps_<id>_el`` while it lives. A process
killed with SIGKILL never removes them; the lock goes with it, and nothing else removes
the files (eProsima/Fast-DDS#5053, #5469), so they pile up in ``/dev/shm`` (64 MB in a
default Docker container). A starter notes what each node owns while it runs
(`owned_segments`, from ``/proc/locks``) and, when the node dies by a signal, removes
those of them that no process holds any more (`remove_orphaned`); a segment whose lock is
held is never touched. The same goes for a participant's port segments
(``fastrtps_port<N>``, locked by the participant that listens on the port). `SegmentNotes`
keeps those notes for a starter (the launcher's `GraphProcesses`, the test kit).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
import fcntl
import math
import os
from pathlib import Path
import time

SHM = Path('/dev/shm')
PROC_LOCKS = Path('/proc/locks')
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


def owned_segments(pid: int, shm: Path = SHM, proc_locks: Path = PROC_LOCKS) -> set[str]:
    """Names of the segments (``fastrtps_<id>``) whose lock the process ``pid`` holds."""
    return segments_of([pid], shm, proc_locks)[pid]


def segments_of(pids: Collection[int], shm: Path = SHM, proc_locks: Path = PROC_LOCKS
                ) -> dict[int, set[str]]:
    """pid -> the names of the segments whose lock it holds, for each of ``pids`` (one read
    of ``proc_locks`` and of ``shm`` for all)."""
    found: dict[int, set[str]] = {pid: set() for pid in pids}
    try:
        lines = proc_locks.read_text().splitlines()
    except OSError:
        return found
    held: dict[int, set[tuple[int, int, int]]] = {}
    wanted = {str(pid): pid for pid in pids}
    for line in lines:
        fields = line.split()
        # '8: FLOCK  ADVISORY  WRITE 32456 00:1c:60327 0 EOF': major and minor in hex, the
        # inode in decimal (a waiter's line has '->' after the number, and is skipped)
        if len(fields) >= 6 and fields[1] == 'FLOCK' and fields[4] in wanted:
            try:
                major, minor, inode = fields[5].split(':')
                key = (int(major, 16), int(minor, 16), int(inode))
            except ValueError:
                continue
            held.setdefault(wanted[fields[4]], set()).add(key)
    if held:
        locks = _segment_locks(shm)
        for pid, keys in held.items():
            found[pid] = {locks[key] for key in keys if key in locks}
    return found


class SegmentNotes:
    """What each of a starter's processes holds, noted while it runs, for removing once it
    died by a signal: `note` (at most every ``interval`` s unless forced) records the
    segments of each named pid; `remove` removes those of one name that nobody holds any
    more (`remove_orphaned`) and forgets them; ``removed`` counts what it removed."""

    def __init__(self, interval: float = 1.0, shm: Path = SHM,
                 proc_locks: Path = PROC_LOCKS) -> None:
        self.interval = interval
        self.shm = shm
        self.proc_locks = proc_locks
        #: name -> (pid, the segments it was seen holding)
        self.held: dict[str, tuple[int, set[str]]] = {}
        self.removed = 0
        self._last = -math.inf

    def note(self, pids: Mapping[str, int], force: bool = False) -> None:
        """Note the segments each process of ``pids`` (name -> pid) holds now (a name's
        earlier notes are kept while its pid is the same)."""
        now = time.monotonic()
        if not pids or (not force and now - self._last < self.interval):
            return
        self._last = now
        owned = segments_of(set(pids.values()), self.shm, self.proc_locks)
        for name, pid in pids.items():
            before = self.held.get(name)
            seen = before[1] if before is not None and before[0] == pid else set()
            self.held[name] = (pid, seen | owned[pid])

    def remove(self, name: str) -> list[str]:
        """Remove the segments noted for ``name`` that nobody holds; the names removed."""
        _, names = self.held.pop(name, (0, set()))
        removed = remove_orphaned(sorted(names), self.shm)
        self.removed += len(removed)
        return removed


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
