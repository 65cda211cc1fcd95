"""Fast DDS segments left by a killed process: which a process owns, and removing only
those that nobody holds."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest

from pendubot_lab.rig.dds_segments import (
    SegmentNotes,
    is_orphaned,
    owned_segments,
    remove_orphaned,
    segment_names,
)

pytestmark = pytest.mark.unit


def make_segment(shm: Path, name: str) -> Path:
    (shm / name).write_bytes(b'\0' * 64)
    lock = shm / (name + '_el')
    lock.write_bytes(b'')
    return lock


def test_a_held_segment_is_owned_by_its_holder_and_never_removed(tmp_path: Path) -> None:
    held = make_segment(tmp_path, 'fastrtps_00000000000000aa')
    make_segment(tmp_path, 'fastrtps_00000000000000bb')
    fd = os.open(held, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        assert owned_segments(os.getpid(), tmp_path) == {'fastrtps_00000000000000aa'}
        assert not is_orphaned('fastrtps_00000000000000aa', tmp_path)
        assert is_orphaned('fastrtps_00000000000000bb', tmp_path)
        removed = remove_orphaned(sorted(segment_names(tmp_path)), tmp_path)
        assert removed == ['fastrtps_00000000000000bb']
        assert sorted(p.name for p in tmp_path.iterdir()) == [
            'fastrtps_00000000000000aa', 'fastrtps_00000000000000aa_el']
    finally:
        os.close(fd)
    assert remove_orphaned(['fastrtps_00000000000000aa'], tmp_path) == [
        'fastrtps_00000000000000aa']
    assert list(tmp_path.iterdir()) == []


def test_a_free_port_segment_goes_too_and_other_files_stay(tmp_path: Path) -> None:
    make_segment(tmp_path, 'fastrtps_port7411')
    (tmp_path / 'sem.mp-xyz').write_bytes(b'')
    make_segment(tmp_path, 'fastrtps_00000000000000cc')
    assert segment_names(tmp_path) == {'fastrtps_00000000000000cc', 'fastrtps_port7411'}
    assert remove_orphaned(['sem.mp-xyz', '../etc', 'fastrtps_port7411_el'], tmp_path) == []
    assert remove_orphaned(['fastrtps_port7411'], tmp_path) == ['fastrtps_port7411']
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'fastrtps_00000000000000cc', 'fastrtps_00000000000000cc_el', 'sem.mp-xyz']


def test_a_process_that_holds_nothing_owns_nothing(tmp_path: Path) -> None:
    make_segment(tmp_path, 'fastrtps_00000000000000dd')
    assert owned_segments(os.getpid(), tmp_path) == set()
    assert owned_segments(os.getpid(), tmp_path / 'missing') == set()


def test_notes_keep_what_a_process_held_and_remove_it_only_once_nobody_holds_it(
        tmp_path: Path) -> None:
    lock = make_segment(tmp_path, 'fastrtps_00000000000000ee')
    make_segment(tmp_path, 'fastrtps_00000000000000ff')  # another process's: never noted
    notes = SegmentNotes(interval=60.0, shm=tmp_path)
    fd = os.open(lock, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        notes.note({'node': os.getpid()})
        assert notes.held == {'node': (os.getpid(), {'fastrtps_00000000000000ee'})}
        notes.note({'node': os.getpid()})  # within the interval: not read again
        assert notes.remove('node') == []  # still held: stays (and is forgotten)
        assert segment_names(tmp_path) == {'fastrtps_00000000000000ee',
                                           'fastrtps_00000000000000ff'}
        notes.note({'node': os.getpid()}, force=True)
    finally:
        os.close(fd)
    notes.note({'node': os.getpid()}, force=True)  # holds nothing now: the note is kept
    assert notes.held['node'][1] == {'fastrtps_00000000000000ee'}
    assert notes.remove('node') == ['fastrtps_00000000000000ee']
    assert notes.removed == 1 and notes.remove('node') == [] and notes.remove('other') == []
    assert segment_names(tmp_path) == {'fastrtps_00000000000000ff'}
