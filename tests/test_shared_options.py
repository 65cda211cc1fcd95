"""The options several tools take are one declaration each (`pendubot_lab.cli.shared_options`):
every tool that takes one shows the same help and default in its --help, and refuses the
same bad value in one line, exit status 2, before it starts anything."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
import subprocess

import pytest

from pendubot_lab.cli import shared_options
from pendubot_lab.cli.option_refusals import LabArgumentParser
from pendubot_lab.rig import launcher
from pendubot_lab.studies.thesis import CONDITIONAL_PARAMETERS
from pendubot_lab.tools import (
    experiment,
    param_tool,
    record,
    robustness,
    scorecard,
    soak,
    start_graph,
    view,
)
from pendubot_model.run_defaults import SAMPLE_RATE_HZ

Main = Callable[[list[str]], int]
#: tool -> (its main, what it needs besides the option, the shared options it takes)
TOOLS: dict[str, tuple[Main, list[str], tuple[str, ...]]] = {
    'start_graph': (start_graph.main, [], ('--namespace', '--domain-id', '--clock', '--rate',
                                           '--nice')),
    'record': (record.main, [], ('--namespace', '--domain-id')),
    'view': (view.main, [], ('--namespace', '--domain-id')),
    'soak': (soak.main, [], ('--namespace', '--domain-id', '--rate', '--nice')),
    'param_tool': (param_tool.main, ['list', 'pendubot_sim'], ('--domain-id',)),
    'experiment': (experiment.main, [], ('--workers', '--dask-scheduler')),
    'robustness': (robustness.main, [], ('--workers', '--dask-scheduler')),
    'scorecard': (scorecard.main, ['--law', 'none'], ('--workers', '--dask-scheduler')),
}
#: option -> a value every tool that takes it refuses, and what the refusal says
BAD = {
    '--namespace': ('rig 2', "--namespace 'rig 2': namespace must not"),
    '--domain-id': ('300', '--domain-id 300: must be in 0..232'),
    '--clock': ('fast', "argument --clock: invalid choice: 'fast'"),
    '--rate': ('0', '--rate 0: must be in 50..5000 Hz'),
    '--nice': ('40', '--nice 40: must be in -20..19'),
    '--workers': ('0', '--workers 0: must be at least 1'),
}
CASES = [(tool, option) for tool, (_, _, options) in TOOLS.items() for option in options]
REFUSALS = [(tool, option) for tool, option in CASES if option in BAD]


def declared(real_time: bool = False) -> dict[str, argparse.Action]:
    """Each shared option's one declaration, by its flag (``real_time``: --rate's of a tool
    that runs the real-time graph)."""
    parser = argparse.ArgumentParser()
    actions = [*shared_options.add_rig_options(parser), shared_options.add_clock(parser),
               shared_options.add_rate(parser, real_time), shared_options.add_nice(parser, None),
               *shared_options.add_pool_options(parser)]
    return {action.option_strings[0]: action for action in actions}


def usage_of(action: argparse.Action) -> str:
    """``--rate RATE``, ``--clock {realtime,lockstep}``: the option as --help lists it."""
    if action.choices:
        return f"{action.option_strings[0]} {{{','.join(action.choices)}}}"
    return f'{action.option_strings[0]} {action.metavar or action.dest.upper()}'


def help_text(tool: str, capsys: pytest.CaptureFixture[str]) -> str:
    """The tool's --help, its words joined by single spaces."""
    main, _, _ = TOOLS[tool]
    with pytest.raises(SystemExit) as done:
        main(['--help'])
    assert done.value.code == 0
    return ' '.join(capsys.readouterr().out.split())


@pytest.mark.parametrize(('tool', 'option'), CASES, ids=[f'{t} {o}' for t, o in CASES])
def test_every_tool_shows_the_one_help_of_a_shared_option(
        tool: str, option: str, capsys: pytest.CaptureFixture[str]) -> None:
    action = declared(real_time=tool in ('start_graph', 'soak'))[option]
    text = help_text(tool, capsys)
    assert usage_of(action) in text
    said = ' '.join(action.help.split())
    if option == '--nice':  # the default is each tool's (test_the_defaults_are_the_declared_ones)
        said = said.split(' (default: ')[0]
    assert said in text, f'{tool} --help: {text}'


def test_the_help_says_the_default_and_the_range() -> None:
    options = declared()
    assert "(default: the environment's)" in options['--domain-id'].help
    assert '0..232' in options['--domain-id'].help
    assert '50..5000' in options['--rate'].help
    assert f'(default: {SAMPLE_RATE_HZ:g})' in options['--rate'].help
    assert "(default: 'realtime')" in options['--clock'].help
    assert '(default: unchanged)' in options['--nice'].help


def test_the_defaults_are_the_declared_ones() -> None:
    args, _ = start_graph.parse_args([])
    assert (args.namespace, args.domain_id, args.clock, args.rate, args.nice) == (
        '', None, 'realtime', SAMPLE_RATE_HZ, None)
    assert args.mu == CONDITIONAL_PARAMETERS['mu'].default
    args = soak.parse_args([])
    assert (args.namespace, args.domain_id, args.rate, args.nice) == ('', None,
                                                                      SAMPLE_RATE_HZ, -10)


@pytest.mark.parametrize(('tool', 'option'), REFUSALS, ids=[f'{t} {o}' for t, o in REFUSALS])
def test_every_tool_refuses_a_bad_shared_option_alike(
        tool: str, option: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    def started(*args: object, **kw: object) -> None:
        raise AssertionError(f'{tool} started something: {args}')

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(subprocess, 'Popen', started)
    monkeypatch.setattr(launcher, 'start_child', started)
    main, rest, _ = TOOLS[tool]
    value, said = BAD[option]
    with pytest.raises(SystemExit) as refused:
        main([option, value, *rest])
    assert refused.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and said in err, err
    assert not list(tmp_path.iterdir()), 'it wrote something'


def test_a_checked_option_checks_only_a_given_value() -> None:
    seen: list[tuple[str, object]] = []
    parser = LabArgumentParser(prog='tool')
    parser.add_argument('--count', '-c', type=int, default=-1, action=shared_options.Checked,
                        check=lambda _parser, option, value: seen.append((option, value)))
    assert parser.parse_args([]).count == -1 and seen == []  # the default is not checked
    assert parser.parse_args(['-c', '3']).count == 3
    assert seen == [('-c', 3)]
