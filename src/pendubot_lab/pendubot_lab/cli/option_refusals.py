"""Refusing a command-line option's value before anything starts: one line, exit status 2.

A bad value is refused with one line naming the option, the value and what is valid, and
exit status 2, before any process starts::

    start_graph: error: --rate 0: must be in 50..5000 Hz

`LabArgumentParser` makes argparse's own refusals (an unknown option, a malformed number)
one line too. The limits are ROS's (namespaces: rclpy; domain ids: `isolation`), a port's,
and a tool's own (durations, counts), stated where it checks them (`check_range`); a
command of one's own must be one that can run (`check_command`), an output one that can be
written (`check_output`, `check_recording_output`). What a node accepts is
`parameter_checks`'s.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shlex
import tempfile
from typing import NoReturn

from rclpy.exceptions import InvalidNamespaceException
from rclpy.validate_namespace import validate_namespace

from pendubot_lab.recording.bag import METADATA_FILE
from pendubot_lab.rig.isolation import ROS_DOMAIN_ID_RANGE
from pendubot_lab.rig.launcher import command_executable

#: TCP ports a server may be given (0: any free one).
PORT_RANGE = (0, 65535)


class LabArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose every refusal is one line, ``prog: error: ...``, status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'{self.prog}: error: {message}\n')


def shown(value: object) -> str:
    """``value`` as the refusal shows it: numbers plainly, odd strings quoted."""
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, str) and (not value or value.split() != [value]):
        return repr(value)
    return str(value)


def range_text(low: float, high: float = math.inf, unit: str = '', above: bool = False) -> str:
    """``'must be in 50..5000 Hz'``, ``'must be at least 1'``, ``'must be greater than 6 s'``."""
    suffix = f' {unit}' if unit else ''
    if math.isinf(high):
        return f"must be {'greater than' if above else 'at least'} {shown(low)}{suffix}"
    return f'must be in {shown(low)}..{shown(high)}{suffix}'


def refuse(parser: argparse.ArgumentParser, option: str, value: object, why: str) -> NoReturn:
    """Refuse ``option``'s ``value``: one line, exit status 2."""
    parser.error(f'{option} {shown(value)}: {why}')


def check_range(parser: argparse.ArgumentParser, option: str, value: float | None,
                low: float, high: float = math.inf, unit: str = '',
                above: bool = False) -> None:
    """Refuse ``value`` unless it is finite and in [low, high] ((low, high] with ``above``);
    None (an option not given) passes."""
    if value is None:
        return
    if not (math.isfinite(value) and (value > low if above else value >= low) and value <= high):
        refuse(parser, option, value, range_text(low, high, unit, above))


def check_command(parser: argparse.ArgumentParser, option: str, text: str) -> list[str]:
    """The words of a command of one's own (split as a shell would); refuses one that
    cannot be split, is empty, or whose program cannot be found
    (`launcher.command_executable`), also a ``python FILE.py`` whose file is missing."""
    try:
        words = shlex.split(text)
    except ValueError as err:
        refuse(parser, option, text, f'cannot be split into words: {err}')
    if not words:
        refuse(parser, option, text, 'names no program')
    try:
        command_executable(words[0])
    except FileNotFoundError as err:
        refuse(parser, option, text, f'cannot be run: {err}')
    if (os.path.basename(words[0]).startswith('python') and len(words) > 1
            and words[1].endswith('.py') and not os.path.isfile(words[1])):
        refuse(parser, option, text, f'cannot be run: no such file {words[1]!r}')
    return words


def check_namespace(parser: argparse.ArgumentParser, option: str, namespace: str) -> None:
    """Refuse a namespace ROS would refuse ('' and ``'/'``: the root, pass)."""
    if not namespace.strip('/'):
        return
    try:
        validate_namespace('/' + namespace.lstrip('/'))
    except InvalidNamespaceException as err:
        reason = str(err).split('\n')[0].removeprefix('Invalid namespace: ').rstrip(':')
        refuse(parser, option, namespace, reason)


def check_domain_id(parser: argparse.ArgumentParser, option: str, domain_id: int | None) -> None:
    """Refuse a ``ROS_DOMAIN_ID`` outside `isolation.ROS_DOMAIN_ID_RANGE`."""
    check_range(parser, option, domain_id, *ROS_DOMAIN_ID_RANGE)


def check_port(parser: argparse.ArgumentParser, option: str, port: int) -> None:
    """Refuse a port outside `PORT_RANGE`."""
    check_range(parser, option, port, *PORT_RANGE)


def output_problem(path: Path | str, directory: bool = True) -> str | None:
    """Why ``path`` cannot be written as an output directory (or, ``directory=False``, a
    file), None if it can: the nearest existing folder on the way must let this process
    create in it, which is tried (a folder made and removed at once)."""
    path = Path(os.path.abspath(path))
    if path.exists() and path.is_dir() != directory:
        return 'it is a file, not a directory' if directory else 'it is a directory'
    folder = path if directory and path.is_dir() else path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        return f'{folder} is a file, not a directory'
    try:
        os.rmdir(tempfile.mkdtemp(prefix='.write-probe-', dir=folder))
    except OSError as err:
        return f'nothing can be created in {folder} ({err.strerror})'
    if path.is_file() and not os.access(path, os.W_OK):
        return 'it cannot be overwritten'
    return None


def check_output(parser: argparse.ArgumentParser, option: str, path: Path | str,
                 directory: bool = True) -> None:
    """Refuse an output that cannot be written (see `output_problem`)."""
    problem = output_problem(path, directory)
    if problem:
        refuse(parser, option, str(path), f'cannot be written: {problem}')


def check_recording_output(parser: argparse.ArgumentParser, option: str, path: Path) -> None:
    """Refuse a recording's output (`bag_writer.open_writer`: a ``.mcap`` file, else a bag
    directory) that cannot be written, or a directory that holds files but no bag: writing
    a bag replaces the recording in its directory (its ``.mcap`` files), so only a new or
    empty directory or a bag is taken."""
    directory = path.suffix != '.mcap'
    check_output(parser, option, path, directory)
    if directory and path.is_dir() and any(path.iterdir()) \
            and not (path / METADATA_FILE).exists():
        refuse(parser, option, str(path), 'holds files but no bag: give a new or empty '
               'directory, or a bag to replace')
