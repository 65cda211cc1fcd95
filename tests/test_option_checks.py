"""Bad values are refused before anything starts: the starter, the recorder, the view, the
experiment, the robustness and the scorecard tools check their options against the ranges
the nodes declare (`pendubot_lab.cli.parameter_checks`), print one line naming the option,
the value and what is valid (`pendubot_lab.cli.option_refusals`), exit with status 2 and
start no process."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys

import pytest

from pendubot_controller import controller_node
from pendubot_lab.cli.option_refusals import (
    LabArgumentParser,
    check_recording_output,
    output_problem,
    range_text,
)
from pendubot_lab.cli.parameter_checks import (
    check_ros_args,
    parameter_overrides,
    spec_refusal,
    spec_unit,
)
from pendubot_lab.recording.bag import METADATA_FILE
from pendubot_lab.rig import launcher
from pendubot_lab.studies.experiment import SWEEPABLE
from pendubot_lab.tools import experiment, record, robustness, scorecard, start_graph, view
from pendubot_msgs_py.names import CONTROLLER_NODE, SIM_NODE
from pendubot_sim import sim_node

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
SPECS = {s.name: s for s in [*sim_node.PARAMETERS, *controller_node.PARAMETERS]}


def spec_range(name: str) -> str:
    """'low..high' of a node parameter, as its ParamSpec declares it."""
    low, high = SPECS[name].float_range or SPECS[name].int_range
    return f'{low:g}..{high:g}'


# (script, arguments, what the one line says: option and value, then the valid range)
REFUSED = [
    ('start_graph.py', ['--mu', '-1'], '--mu -1: must be in ' + spec_range('mu')),
    ('start_graph.py', ['--rate', '0'], '--rate 0: must be in ' + spec_range('rate_hz') + ' Hz'),
    ('start_graph.py', ['--rate', '100000'], '--rate 100000: must be in '
     + spec_range('rate_hz') + ' Hz'),
    ('start_graph.py', ['--disturbance', 'nan'], '--disturbance nan: must be in '
     + spec_range('disturbance_voltage') + ' V'),
    ('start_graph.py', ['--', '-p', 'pendubot_sim:hidden_torque:=30'],
     '-p pendubot_sim:hidden_torque:=30: must be in ' + spec_range('hidden_torque') + ' V'),
    ('start_graph.py', ['--namespace', 'rig 2'], "--namespace 'rig 2': namespace must not"),
    ('record.py', ['--output', '/proc/nope/run'], '--output /proc/nope/run: cannot be written'),
    ('record.py', ['--output', 'out/r', '--duration', '-1'], '--duration -1: must be at least'),
    ('view.py', ['--port', '70000'], '--port 70000: must be in 0..65535'),
    ('experiment.py', ['--sweep', 'rate=100000'], '--sweep rate=100000: rate 100000: must be '
     'in ' + spec_range('rate_hz') + ' Hz'),
    ('experiment.py', ['--controller', 'mu=-1'], '--controller mu=-1: must be in '
     + spec_range('mu')),
    ('experiment.py', ['--output', '/proc/nope/exp'], '--output /proc/nope/exp: cannot be '
     'written'),
    ('robustness.py', ['--duration', '3'], '--duration 3: must be greater than 6 s'),
    ('robustness.py', ['--output', '/proc/nope/rob'], '--output /proc/nope/rob: cannot be '
     'written'),
    ('robustness.py', ['--law', 'bogus'], '--law bogus: '),
    ('experiment.py', ['--law', 'bogus'], '--law bogus: '),
    ('experiment.py', ['--law', 'none', '--sweep', 'mu=0.1'], '--law none: not with --sweep'),
    ('scorecard.py', [], 'the following arguments are required: --law'),
    ('scorecard.py', ['--law', 'bogus'], '--law bogus: '),
    ('scorecard.py', ['--law', 'none', '--runs', '0'], '--runs 0: must be at least 1'),
    ('scorecard.py', ['--law', 'none', '--robustness-runs', '-1'],
     '--robustness-runs -1: must be at least 1'),
    ('scorecard.py', ['--law', 'none', '--duration', '3'], '--duration 3: must be greater '
     'than 6 s'),
    ('scorecard.py', ['--law', 'none', '--robustness-duration', 'inf'],
     '--robustness-duration inf: must be greater than 6 s'),
    ('scorecard.py', ['--law', 'none', '--workers', '0'], '--workers 0: must be at least 1'),
    ('scorecard.py', ['--law', 'none', '--criteria', 'wind'], "--criteria wind: unknown 'wind'"),
    ('scorecard.py', ['--law', 'none', '--output', '/proc/nope/sc'], '--output /proc/nope/sc: '
     'cannot be written'),
]


@pytest.mark.graph
@pytest.mark.parametrize(('script', 'args', 'said'), REFUSED,
                         ids=[f'{s} {" ".join(a)}' for s, a, _ in REFUSED])
def test_a_bad_value_is_refused_in_one_line_with_status_2(script: str, args: list[str],
                                                           said: str, tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(SCRIPTS / script), *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == '', 'it started something'
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'{script}: error: {said}'), lines[0]
    assert not list(tmp_path.iterdir()), 'it wrote something'


TOOLS = {
    'start_graph': (start_graph.main, ['--rate', '0']),
    'start_graph -p': (start_graph.main, ['--', '-p', 'pendubot_sim:rate_hz:=500']),
    'record': (record.main, ['--output', '/proc/nope/run']),
    'view': (view.main, ['--max-rate', '-5']),
    'experiment': (experiment.main, ['--plant', 'viscous=20,0']),
    'robustness': (robustness.main, ['--runs', '0']),
    'scorecard': (scorecard.main, ['--law', 'bogus']),
}


@pytest.mark.parametrize('tool', TOOLS)
def test_a_refused_tool_starts_no_process(tool: str, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    def started(*args: object, **kw: object) -> None:
        raise AssertionError(f'{tool} started something: {args}')

    monkeypatch.setattr(subprocess, 'Popen', started)
    monkeypatch.setattr(launcher, 'start_child', started)
    monkeypatch.setattr(experiment, 'lab_executor', started)
    monkeypatch.setattr(robustness, 'lab_executor', started)
    monkeypatch.setattr(scorecard, 'lab_executor', started)
    main, argv = TOOLS[tool]
    with pytest.raises(SystemExit) as refused:
        main(argv)
    assert refused.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and ': error: ' in err, err


def test_good_values_pass() -> None:
    args, ros_args = start_graph.parse_args(
        ['--clock', 'lockstep', '--mu', '0.15', '--rate', '1000', '--namespace', '/rig2',
         '--', '-p', 'pendubot_sim:hidden_torque:=0.3', '-p', 'pendubot_controller:'
         'gain_source:=model', '-p', 'pendubot_controller:target_q1:=1.0', '--log-level',
         'warn'])
    assert (args.mu, args.rate, ros_args[-1]) == (0.15, 1000.0, 'warn')
    args = experiment.parse_args(['--sweep', 'counts=1250,5000', '--plant', 'coulomb=0.15,0',
                                  '--controller', 'gain_source=model', '--output', 'out/x'])
    assert args.swept == ('counts', [1250, 5000])
    assert dict(args.overrides.plant) == {'coulomb': (0.15, 0.0)}


def test_every_sweepable_setting_is_checked_against_a_node_parameter() -> None:
    assert set(experiment.SWEPT_PARAMETERS) == set(SWEEPABLE)


def test_refusals_say_the_nodes_own_range_and_unit() -> None:
    rate = SPECS['rate_hz']
    assert spec_unit(rate) == 'Hz' and spec_unit(SPECS['viscous']) == 'V s/rad'
    assert spec_refusal(rate, 0.0) == range_text(*rate.float_range, unit='Hz')
    assert spec_refusal(rate, 500.0) is None
    assert spec_refusal(SPECS['viscous'], (0.1, 20.0)) == 'must be 2 numbers, each in 0..10 V ' \
        's/rad'
    assert range_text(1) == 'must be at least 1'
    assert range_text(6.0, unit='s', above=True) == 'must be greater than 6 s'
    assert range_text(0, math.pi) == 'must be in 0..3.14159'


def refusal(check, *args: object) -> str:
    """The one line ``check(parser, *args)`` refuses with ('' if it passes)."""
    parser = LabArgumentParser(prog='tool')
    try:
        check(parser, *args)
    except SystemExit as exit_:
        assert exit_.code == 2
        return 'refused'
    return ''


def test_ros_arguments_are_read_as_ros_reads_them(capsys: pytest.CaptureFixture[str]) -> None:
    assert parameter_overrides(['--log-level', 'warn', '-p', 'mu:=0.2', '--param',
                                '/rig2/pendubot_sim:rate_hz:=1000.0', '-p', 'bad']) == [
        ('mu:=0.2', None, 'mu', '0.2'),
        ('/rig2/pendubot_sim:rate_hz:=1000.0', SIM_NODE, 'rate_hz', '1000.0'),
        ('', None, 'bad', '')]
    base = {SIM_NODE: {}, CONTROLLER_NODE: {}}
    for args, said in ((['-p', 'pendubot_sim:rate_hz:=500'], 'must be a float (write 500.0)'),
                       (['-p', 'pendubot_sim:viscous:=[0,0]'], 'must be 2 floats'),
                       (['-p', 'pendubot_sim:hiden_torque:=0.3'], "no parameter 'hiden_torque'"),
                       (['-p', 'pendubot_controller:target_q1:=1.0'], 'thesis gains'),
                       (['-p', 'pendubot_sim:use_sim_time:=maybe'], '')):
        assert refusal(check_ros_args, args, base) == ('refused' if said else ''), args
        assert said in capsys.readouterr().err
    # A node of one's own, and the lab's nodes' good values, pass.
    assert refusal(check_ros_args, ['-p', 'my_node:rate_hz:=1', '-p', 'epsilon:=0.01',
                                    '-p', 'pendubot_sim:viscous:=[0.1,0.0]'], base) == ''


def test_an_output_that_cannot_be_written_is_named(tmp_path: Path) -> None:
    assert output_problem(tmp_path / 'new' / 'deeper') is None
    assert not (tmp_path / 'new').exists(), 'the check made something'
    a_file = tmp_path / 'file'
    a_file.write_text('')
    assert output_problem(a_file) == 'it is a file, not a directory'
    assert output_problem(a_file / 'run') == f'{a_file} is a file, not a directory'
    assert output_problem(tmp_path, directory=False) == 'it is a directory'
    assert 'nothing can be created in /proc' in output_problem('/proc/nope/run')
    assert output_problem(tmp_path / 'run.mcap', directory=False) is None


def test_a_recording_never_goes_into_a_folder_of_other_files(tmp_path: Path) -> None:
    (tmp_path / 'notes.mcap').write_text('not a recording of this run')
    assert refusal(check_recording_output, '--output', tmp_path) == 'refused'
    bag = tmp_path / 'bag'
    bag.mkdir()
    assert refusal(check_recording_output, '--output', bag) == ''  # empty
    (bag / METADATA_FILE).write_text('')
    (bag / 'bag_0.mcap').write_text('')
    assert refusal(check_recording_output, '--output', bag) == ''  # a bag, replaced
    assert refusal(check_recording_output, '--output', tmp_path / 'x.mcap') == ''
