"""The options several tools take, each declared once here with its help, default and check.

A tool adds one with ``add_<option>(parser)``; its help says what it is, its range and its
default, the same in every tool. A value given is checked while argparse reads it
(`Checked`), so a bad one is refused in one line, exit status 2, before the tool does
anything (a `option_refusals.LabArgumentParser`; a plain parser adds its usage)::

    record.py: error: --domain-id 300: must be in 0..232

- ``--namespace``, ``--domain-id``: the rig a tool starts, records, views or sets
  (`add_rig_options` adds both);
- ``--clock``, ``--rate``: the sim's clock mode and sample rate (its ``clock_mode`` and
  ``rate_hz``: choices and range are the node's);
- ``--nice``: the niceness of the node processes a tool starts;
- ``--workers``, ``--dask-scheduler``: where in-process runs go (`add_pool_options`).

`DefaultsHelpFormatter` shows every other option's default after its help.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import Any

from pendubot_lab.cli.option_refusals import check_domain_id, check_namespace, check_range
from pendubot_lab.cli.parameter_checks import check_spec, node_spec
from pendubot_lab.rig.isolation import ROS_DOMAIN_ID_RANGE
from pendubot_lab.rig.launcher import NICE_RANGE
from pendubot_model.run_defaults import SAMPLE_RATE_HZ
from pendubot_msgs_py.names import SIM_NODE

#: A check of an option's value: (parser, option as typed, value) -> None, or it refuses.
Check = Callable[[argparse.ArgumentParser, str, Any], None]


class Checked(argparse.Action):
    """Stores an option's value once ``check`` (an add_argument keyword) has passed it."""

    def __init__(self, option_strings: Sequence[str], dest: str, check: Check,
                 **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.check = check

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        self.check(parser, option_string or self.dest, values)
        setattr(namespace, self.dest, values)


class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written, and every option's default after its help, unless the
    help says it itself (``(default: ...)``, as the shared options' do)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        if action.default is argparse.SUPPRESS or not action.option_strings \
                or '(default: ' in text:
            return text
        return f'{text} (default: {action.default!r})'.replace('%', '%%')


def add_namespace(parser: argparse.ArgumentParser) -> argparse.Action:
    """``--namespace NS``: the rig's namespace, one ROS takes ('' or ``/``: the root)."""
    return parser.add_argument('--namespace', default='', action=Checked, check=check_namespace,
                               help='namespace of the rig, its nodes and topics, e.g. rig2 '
                               '(default: the root)')


def add_domain_id(parser: argparse.ArgumentParser) -> argparse.Action:
    """``--domain-id N``: the ``ROS_DOMAIN_ID`` (None: the environment's)."""
    low, high = ROS_DOMAIN_ID_RANGE
    return parser.add_argument('--domain-id', type=int, default=None, action=Checked,
                               check=check_domain_id, help=f'ROS_DOMAIN_ID, {low}..{high} '
                               "(default: the environment's)")


def add_rig_options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """``--namespace`` and ``--domain-id``: which rig."""
    return [add_namespace(parser), add_domain_id(parser)]


def add_clock(parser: argparse.ArgumentParser) -> argparse.Action:
    """``--clock``: the sim's ``clock_mode`` (its choices and default)."""
    spec = node_spec(SIM_NODE, 'clock_mode')
    return parser.add_argument('--clock', choices=spec.choices, default=spec.default,
                               help='realtime: wall-clock sampling like the hardware; lockstep: '
                               'one step per answer, on simulated time (/clock) '
                               f'(default: {spec.default!r})')


def add_rate(parser: argparse.ArgumentParser, real_time: bool = False) -> argparse.Action:
    """``--rate HZ``: the sample rate, checked against the sim's ``rate_hz``; ``real_time``:
    the tool runs the real-time graph, and the help says which rates keep up."""
    spec = node_spec(SIM_NODE, 'rate_hz')
    assert spec.float_range is not None, 'the sim declares rate_hz with its range'
    low, high = spec.float_range
    pace = '; 200 Hz to 1 kHz keep real time' if real_time else ''

    def check(parser: argparse.ArgumentParser, option: str, value: float) -> None:
        check_spec(parser, option, value, spec)

    return parser.add_argument('--rate', type=float, default=SAMPLE_RATE_HZ, action=Checked,
                               check=check, help=f'sample rate [Hz], {low:g}..{high:g}{pace} '
                               f'(default: {SAMPLE_RATE_HZ:g})')


def add_nice(parser: argparse.ArgumentParser, default: int | None) -> argparse.Action:
    """``--nice N``: the niceness of the node processes the tool starts (None: unchanged)."""
    low, high = NICE_RANGE

    def check(parser: argparse.ArgumentParser, option: str, value: int) -> None:
        check_range(parser, option, value, low, high)

    shown = 'unchanged' if default is None else default
    return parser.add_argument('--nice', type=int, default=default, action=Checked, check=check,
                               help=f'niceness of the node processes, {low}..{high}; -10 keeps '
                               'real time on a busy machine, a negative value needs the '
                               f'privilege (default: {shown})')


def add_pool_options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """``--workers N`` and ``--dask-scheduler ADDRESS``: where in-process runs go."""

    def at_least_one(parser: argparse.ArgumentParser, option: str, value: int) -> None:
        check_range(parser, option, value, 1)

    return [
        parser.add_argument('--workers', type=int, default=None, action=Checked,
                            check=at_least_one, help='local processes for the in-process runs, '
                            'at least 1 (default: one per core)'),
        parser.add_argument('--dask-scheduler', metavar='ADDRESS',
                            help='send the in-process runs to this Dask distributed scheduler '
                            '(e.g. tcp://host:8786) instead of a local process pool'),
    ]
