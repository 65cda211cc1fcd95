"""The packages' layout: dependencies point one way, and every import has its exec_depend.

The interface (pendubot_msgs_py) and the nominal model (pendubot_model) are at the bottom;
the three nodes' packages use only those; pendubot_lab, which runs and analyses the lab,
stands on all of them, and nothing imports it. Inside pendubot_lab the wings (rig,
recording, loop, cli, view, studies, course, learning, bench, tools) import one way too,
with no circle. Each package.xml names a rosdep key for every package its modules import,
so that ``rosdep install`` on a Jazzy machine brings what ``colcon build`` and ``ros2 run``
need.
"""

from __future__ import annotations

import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.parent.name for p in SRC.glob('*/package.xml'))
#: A package of a user's own, beside the lab's six (examples/pendubot_example_laws).
EXAMPLES = SRC.parent / 'examples'

#: What each package may import of the others.
ALLOWED = {
    'pendubot_msgs_py': {'pendubot_model'},
    'pendubot_model': set(),
    'pendubot_sim': {'pendubot_msgs_py', 'pendubot_model'},
    'pendubot_observer': {'pendubot_msgs_py', 'pendubot_model'},
    'pendubot_controller': {'pendubot_msgs_py', 'pendubot_model'},
    'pendubot_lab': {'pendubot_msgs_py', 'pendubot_model', 'pendubot_sim',
                     'pendubot_observer', 'pendubot_controller'},
}
#: rosdep key of each imported module that is neither the standard library nor ours.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'matplotlib': 'python3-matplotlib',
    'yaml': 'python3-yaml',
    'websockets': 'python3-websockets',
    'dask': 'python3-dask',
    'distributed': 'python3-distributed',
    'mcap': 'python3-mcap-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
    'gymnasium': 'python3-gymnasium-pip',
    'rclpy': 'rclpy',
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'diagnostic_msgs': 'diagnostic_msgs',
    'rcl_interfaces': 'rcl_interfaces',
    'rosgraph_msgs': 'rosgraph_msgs',
    'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs',
}


def imported_modules(package: str, root: Path = SRC) -> set[str]:
    """Top-level names of every module the package's Python files import (the package is
    ``root/<package>``)."""
    names: set[str] = set()
    for path in (root / package / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - {'__future__'}


def exec_depends(package: str, root: Path = SRC) -> set[str]:
    manifest = ET.parse(root / package / 'package.xml').getroot()
    assert manifest.findtext('name') == package
    return ({e.text for e in manifest.iter('exec_depend')}
            | {e.text for e in manifest.iter('depend')})


def test_the_layout_has_its_six_packages() -> None:
    assert PACKAGES == sorted(ALLOWED)


@pytest.mark.parametrize('package', PACKAGES)
def test_dependencies_point_down(package: str) -> None:
    ours = {m for m in imported_modules(package) if m in ALLOWED} - {package}
    assert ours <= ALLOWED[package], f'{package} imports {sorted(ours - ALLOWED[package])}'


@pytest.mark.parametrize('package', PACKAGES)
def test_every_import_has_its_exec_depend_and_no_more(package: str) -> None:
    modules = imported_modules(package) - {package}
    unknown = {m for m in modules if m not in ALLOWED and m not in ROSDEP_KEYS}
    assert not unknown, f'{package} imports {sorted(unknown)}: which rosdep key is that?'
    needed = {m if m in ALLOWED else ROSDEP_KEYS[m] for m in modules}
    declared = exec_depends(package)
    assert needed <= declared, f'{package}/package.xml lacks {sorted(needed - declared)}'
    assert declared <= needed, f'{package}/package.xml declares {sorted(declared - needed)}'


def test_pip_only_keys_are_pinned_in_the_requirements() -> None:
    requirements = (SRC.parent / 'requirements.txt').read_text()
    for module, key in ROSDEP_KEYS.items():
        if key.endswith('-pip'):
            pip_name = key.removeprefix('python3-').removesuffix('-pip')
            assert f'\n{pip_name}==' in requirements, f'{module}: {pip_name} is not pinned'


def test_the_example_package_needs_only_the_controller_and_the_model() -> None:
    package = 'pendubot_example_laws'
    modules = imported_modules(package, EXAMPLES) - {package}
    assert modules == {'pendubot_controller', 'pendubot_model'}, sorted(modules)
    assert exec_depends(package, EXAMPLES) == modules


#: pendubot_lab's wings, from the top down, and which of the others each may import.
LAB = SRC / 'pendubot_lab' / 'pendubot_lab'
WINGS = {
    'tools': {'bench', 'course', 'learning', 'studies', 'view', 'cli', 'loop', 'recording',
              'rig'},
    'bench': {'learning', 'studies', 'view', 'cli', 'loop', 'recording', 'rig'},
    'course': {'studies', 'loop', 'recording', 'rig'},
    'learning': {'loop'},
    'studies': {'loop', 'recording', 'rig'},
    'view': {'recording', 'rig'},
    'cli': {'recording', 'rig'},
    'loop': set(),
    'recording': set(),
    'rig': set(),
}
#: A wing with more modules than this should be split.
MAX_MODULES_PER_FOLDER = 15


def lab_module(path: Path) -> str:
    return '.'.join(('pendubot_lab', *path.relative_to(LAB).with_suffix('').parts))


def lab_imports(path: Path) -> set[str]:
    """The pendubot_lab modules (dotted, or a wing) that the file at ``path`` imports."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names if a.name.startswith('pendubot_lab.')}
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f'{path}: a relative import; the wings import absolutely'
            if node.module.startswith('pendubot_lab'):
                names |= {f'{node.module}.{a.name}' for a in node.names}
    return names


def test_pendubot_lab_is_all_wings_each_saying_what_it_may_import() -> None:
    loose = sorted(p.name for p in LAB.glob('*.py') if p.name != '__init__.py')
    assert not loose, f'modules outside the wings: {loose}'
    assert sorted(p.parent.name for p in LAB.glob('*/__init__.py')) == sorted(WINGS)
    for wing in WINGS:
        doc = ast.get_docstring(ast.parse((LAB / wing / '__init__.py').read_text()))
        assert doc and 'May import' in doc, f'{wing}/__init__.py does not say what it may import'
        modules = [p for p in (LAB / wing).glob('*.py') if p.name != '__init__.py']
        assert len(modules) <= MAX_MODULES_PER_FOLDER, f'{wing} holds {len(modules)} modules'


@pytest.mark.parametrize('wing', sorted(WINGS))
def test_a_wing_imports_only_the_wings_below_it(wing: str) -> None:
    for path in sorted((LAB / wing).rglob('*.py')):
        used = {name.split('.')[1] for name in lab_imports(path)} - {wing}
        assert used <= WINGS[wing], f'{lab_module(path)} imports {sorted(used - WINGS[wing])}'


def test_the_lab_modules_import_no_circle() -> None:
    modules = {lab_module(p): p for p in LAB.rglob('*.py')}
    imports = {name: lab_imports(path) for name, path in modules.items()}  # each parsed once
    edges = {name: {m for m in modules
                    if any(i == m or i.startswith(m + '.') for i in imports[name])
                    and m != name and not m.endswith('__init__')}
             for name in modules}
    done: set[str] = set()

    def visit(name: str, path: tuple[str, ...]) -> None:
        if name in path:
            raise AssertionError('import circle: ' + ' -> '.join(path[path.index(name):]
                                                                 + (name,)))
        if name in done:
            return
        for other in sorted(edges[name]):
            visit(other, (*path, name))
        done.add(name)

    for name in sorted(modules):
        visit(name, ())
