"""src/ as a ROS 2 Jazzy workspace: colcon builds it, and the install space runs the lab.

colcon comes from PyPI (colcon-common-extensions, ros-jazzy-ament-package, pinned in
requirements.txt); the build uses this environment's Python, as a Jazzy install's colcon
uses the system's. After ``source install/setup.bash`` every node and tool is
``install/<package>/lib/<package>/<name>``, which is what ``ros2 run <package> <name>``
executes, and the starter runs a short lockstep graph whose nodes are those executables.
The workspace holds examples/ beside src/, as a user's own package would sit beside the
lab's: its balance law is found by name in the install space, as the controller finds it.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.slow]

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in (REPO_ROOT / 'src').glob('*/package.xml'))
#: The packages of examples/ (a user's own, beside the lab's), built in the same workspace.
EXAMPLES = sorted(p.parent.name for p in (REPO_ROOT / 'examples').glob('*/package.xml'))


def console_scripts(package: str) -> dict[str, str]:
    """name -> 'module:function' of the console scripts in a package's setup.py."""
    tree = ast.parse((REPO_ROOT / 'src' / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    entries = ast.literal_eval(value)
                    return dict(tuple(p.strip() for p in e.split('=')) for e in entries)
    return {}


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    """A Jazzy workspace with a copy of src/ and examples/, built by colcon; its root."""
    root = tmp_path_factory.mktemp('ws')
    for tree in ('src', 'examples'):
        shutil.copytree(REPO_ROOT / tree, root / tree, ignore=shutil.ignore_patterns(
            '*.egg-info', '__pycache__', 'build', 'install', 'log'))
    colcon = Path(sys.executable).parent / 'colcon'
    env = {k: v for k, v in os.environ.items() if not k.startswith(('AMENT_', 'COLCON_'))}
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    build = subprocess.run([str(colcon), 'build', '--event-handlers', 'console_cohesion+'],
                           cwd=root, env=env, capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-4000:] + build.stderr[-4000:]
    assert f'Summary: {len(PACKAGES) + len(EXAMPLES)} packages finished' in build.stdout, \
        build.stdout[-2000:]
    return root


def sourced(workspace: Path, command: str, timeout: float = 120.0
            ) -> subprocess.CompletedProcess:
    """``command`` in bash after ``source install/setup.bash``, in the workspace."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(('AMENT_', 'COLCON_'))}
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    return subprocess.run(['bash', '-c', f'source install/setup.bash && {command}'],
                          cwd=workspace, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_every_package_is_built_with_its_manifest_and_index_entry(workspace: Path) -> None:
    assert 'pendubot_example_laws' in EXAMPLES
    for package in PACKAGES + EXAMPLES:
        share = workspace / 'install' / package / 'share'
        assert (share / package / 'package.xml').is_file()
        assert (share / 'ament_index' / 'resource_index' / 'packages' / package).is_file()


def test_every_node_and_tool_is_where_ros2_run_looks(workspace: Path) -> None:
    expected = {(p, name) for p in PACKAGES for name in console_scripts(p)}
    assert {('pendubot_sim', 'pendubot_sim'), ('pendubot_observer', 'pendubot_observer'),
            ('pendubot_controller', 'pendubot_controller')} <= expected
    for tool in ('start_graph', 'param_tool', 'record', 'experiment', 'bench', 'view',
                 'robustness', 'scorecard'):
        assert ('pendubot_lab', tool) in expected
    for package, name in expected:
        path = workspace / 'install' / package / 'lib' / package / name
        assert path.is_file() and os.access(path, os.X_OK), path
    helps = sourced(workspace, ' && '.join(
        f'install/pendubot_lab/lib/pendubot_lab/{tool} --help >/dev/null'
        for tool in ('start_graph', 'param_tool', 'record', 'experiment', 'view',
                     'scorecard')))
    assert helps.returncode == 0, helps.stderr[-3000:]


def test_sourced_install_space_finds_its_own_packages_and_nodes(workspace: Path) -> None:
    probe = sourced(workspace, 'python -c "import pendubot_lab, pendubot_sim; '
                    'from pendubot_lab.rig.launcher import executable; '
                    'print(pendubot_lab.__file__); print(pendubot_sim.__file__); '
                    "print(executable('pendubot_sim', 'pendubot_sim')); "
                    "print(executable('view', 'pendubot_lab'))\"")
    assert probe.returncode == 0, probe.stderr[-3000:]
    lab, sim, node, view = probe.stdout.split()
    install = workspace / 'install'
    assert Path(lab).is_relative_to(install / 'pendubot_lab')
    assert Path(sim).is_relative_to(install / 'pendubot_sim')
    assert Path(node) == install / 'pendubot_sim' / 'lib' / 'pendubot_sim' / 'pendubot_sim'
    assert Path(view) == install / 'pendubot_lab' / 'lib' / 'pendubot_lab' / 'view'


def test_install_space_start_graph_runs_a_lockstep_graph_to_balance(workspace: Path) -> None:
    run = sourced(workspace, 'install/pendubot_lab/lib/pendubot_lab/start_graph '
                  '--clock lockstep --duration 3', timeout=180)
    out = run.stdout.replace('\r', '\n')
    assert run.returncode == 0, out[-3000:] + run.stderr[-3000:]
    started = re.search(r'started (.*)', out)
    assert started, out[-3000:]
    pids = dict(re.findall(r'(\w+) \(pid (\d+)\)', started.group(1)))
    assert set(pids) == {'pendubot_sim', 'pendubot_observer', 'pendubot_controller'}
    assert 'phase=balance' in out, out[-3000:]
    assert re.search(r"stopped \(duration reached\): exit codes \{'pendubot_sim': 0, "
                     r"'pendubot_observer': 0, 'pendubot_controller': 0\}", out), out[-2000:]


FIND_LAWS = """
from importlib.metadata import entry_points
for entry in entry_points(group='pendubot_controller.laws'):
    law = entry.load()
    print(entry.name, entry.dist.name, entry.dist.locate_file(''),
          __import__(law.__module__).__file__)
"""


def test_the_install_space_registers_the_example_law_by_name(workspace: Path) -> None:
    found = sourced(workspace, f'python -c "{FIND_LAWS}"')
    assert found.returncode == 0, found.stderr[-3000:]
    laws = {name: rest for name, *rest in (line.split() for line in found.stdout.splitlines())}
    assert {'none', 'integral', 'conditional', 'lqr_integral'} <= set(laws)
    dist, location, module = laws['lqr_integral']
    install = workspace / 'install' / 'pendubot_example_laws'
    assert dist.replace('-', '_') == 'pendubot_example_laws'
    assert Path(location).is_relative_to(install) and Path(module).is_relative_to(install)
    assert Path(laws['conditional'][1]).is_relative_to(workspace / 'install')


def test_install_space_start_graph_balances_with_the_example_law(workspace: Path) -> None:
    run = sourced(workspace, 'install/pendubot_lab/lib/pendubot_lab/start_graph '
                  '--clock lockstep --duration 3 --law lqr_integral --disturbance -1.6 '
                  '-- -p pendubot_controller:law.r:=2.0', timeout=180)
    out = run.stdout.replace('\r', '\n')
    assert run.returncode == 0, out[-3000:] + run.stderr[-3000:]
    assert re.search(r'phase=balance\s+mode=lqr_integral', out), out[-3000:]
