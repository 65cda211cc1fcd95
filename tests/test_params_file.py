"""ROS parameter files as the lab reads and writes them (pendubot_lab.rig.params_file): the
node keys rcl matches (fully qualified, relative to the root, * and **), nested names,
the later file winning, a file that is not of the layout refused naming it, a dump that
reads back as it was written, and a file given to the lab's nodes as its values for each,
where it stands among the arguments (pendubot_lab.rig.launcher.ros_args_for)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pendubot_lab.rig.launcher import ros_args_for
from pendubot_lab.rig.params_file import (
    dump_text,
    matches,
    node_name,
    params_files,
    read_params_file,
    values_for,
)

pytestmark = pytest.mark.unit


def write(tmp_path: Path, text: str, name: str = 'rig.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(('key', 'fqn', 'hit'), [
    ('pendubot_sim', '/pendubot_sim', True),
    ('pendubot_sim', '/rig2/pendubot_sim', False),
    ('/rig2/pendubot_sim', '/rig2/pendubot_sim', True),
    ('/**', '/rig2/pendubot_sim', True),
    ('/**/pendubot_sim', '/pendubot_sim', True),
    ('/**/pendubot_sim', '/a/b/pendubot_sim', True),
    ('/*/pendubot_sim', '/rig2/pendubot_sim', True),
    ('/*/pendubot_sim', '/pendubot_sim', False),
    ('pendubot_*', '/pendubot_observer', True),
])
def test_node_keys_match_as_rcl_matches_them(key: str, fqn: str, hit: bool) -> None:
    assert matches(key, fqn) is hit


def test_nested_names_and_namespaces_flatten_and_the_later_file_wins(tmp_path: Path) -> None:
    first = read_params_file(write(tmp_path, """
/**:
  ros__parameters:
    hidden_torque: 0.3
rig2:
  pendubot_controller:
    ros__parameters:
      law: {mu: 0.15}
      integrator_mode: integral
""", 'a.yaml'))
    second = read_params_file(write(tmp_path, """
/rig2/pendubot_controller:
  ros__parameters:
    integrator_mode: none
""", 'b.yaml'))
    assert values_for([first, second], node_name('rig2', 'pendubot_controller')) == {
        'hidden_torque': 0.3, 'law.mu': 0.15, 'integrator_mode': 'none'}
    assert values_for([first, second], node_name('', 'pendubot_controller')) == {
        'hidden_torque': 0.3}


@pytest.mark.parametrize(('text', 'says'), [
    ('just text', 'must map node names'),
    ('pendubot_sim: 3', 'must hold ros__parameters'),
    ('pendubot_sim: {ros__parameters: [1, 2]}', 'must map names to values'),
    ('a: [b', 'not YAML'),
])
def test_a_file_not_of_the_layout_is_refused_naming_it(tmp_path: Path, text: str,
                                                       says: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ValueError, match=says) as err:
        read_params_file(path)
    assert str(path) in str(err.value)
    with pytest.raises(ValueError, match='cannot be read'):
        read_params_file(tmp_path / 'missing.yaml')


def test_a_dump_reads_back_as_it_was_written(tmp_path: Path) -> None:
    nodes = {'/pendubot_sim': {'rate_hz': 500.0, 'th_scale': (1.0, 1.0, 1.0, 1.0, 1.0),
                               'clock_mode': 'lockstep', 'encoder_counts_per_rev': 1250,
                               'use_sim_time': False},
             '/pendubot_controller': {'law.mu': 0.15, 'law.policy_file': ''}}
    content = read_params_file(write(tmp_path, dump_text(nodes)))
    assert content == {name: {k: list(v) if isinstance(v, tuple) else v
                              for k, v in values.items()} for name, values in nodes.items()}
    assert isinstance(content['/pendubot_sim']['rate_hz'], float)


def test_the_files_are_found_in_the_ros_arguments() -> None:
    assert params_files(['-p', 'a:=1', '--params-file', 'x.yaml', '--params-file', 'y.yaml',
                         '--params-file']) == ['x.yaml', 'y.yaml']


def test_a_file_reaches_each_lab_node_as_its_values_in_the_place_it_was_given(
        tmp_path: Path) -> None:
    path = write(tmp_path, """
/**:
  ros__parameters:
    hidden_torque: 0.3
/pendubot_controller:
  ros__parameters:
    swing_up_method: my_swing.py:Mine
    law.policy_file: ''
""")
    args = ['-p', 'pendubot_sim:hidden_torque:=0.2', '--params-file', str(path),
            '-p', 'pendubot_sim:hidden_torque:=0.1']
    # rcl would apply the file's values for a node's own name after every -p: here the
    # order decides, as the arguments read
    assert ros_args_for('pendubot_sim', args) == [
        '-p', 'hidden_torque:=0.2', '-p', 'hidden_torque:=0.3', '-p', 'hidden_torque:=0.1']
    assert ros_args_for('pendubot_controller', args[2:4]) == [
        '-p', 'hidden_torque:=0.3', '-p', 'swing_up_method:=my_swing.py:Mine',
        '-p', 'law.policy_file:=""']
    assert ros_args_for('pendubot_controller', args[2:4], own=True) == args[2:4]
    assert ros_args_for('pendubot_sim', args[2:4], namespace='rig2') == [
        '-p', 'hidden_torque:=0.3']
