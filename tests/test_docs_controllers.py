"""docs/controllers.md as a user follows it: its law file runs in-process and on the graph."""

from __future__ import annotations

from pathlib import Path
import re
import subprocess
import sys

import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate

from testkit.processes import spawn

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / 'docs' / 'controllers.md').read_text()


def code_block(first_line: str) -> str:
    """The fenced Python block of the doc that starts with ``first_line``."""
    for block in re.findall(r'```python\n(.*?)```', DOC, re.S):
        if block.startswith(first_line):
            return block
    raise AssertionError(f'no block starting {first_line!r} in docs/controllers.md')


@pytest.fixture(scope='module')
def law_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('doc_law') / 'my_law.py'
    path.write_text(code_block('# my_law.py'))
    return path


def test_the_docs_law_balances_against_the_disturbance_in_process(law_file) -> None:
    snippet = code_block('from pendubot_controller.supervisor import SupervisorSettings')
    assert "'my_law.py:ClampedIntegralLaw'" in snippet
    names: dict = {}
    exec(snippet.replace('my_law.py', str(law_file)).replace('print(', 'found = ('), names)
    catch, z = names['found']
    assert catch is not None and catch < 5.0
    run = names['run']
    assert abs(z) <= 0.2
    # the clamped integral holds the -1.6 V: link 1 ends near its target
    assert abs(run.x[-1000:, 0].mean() - 1.309) < 0.02


def test_the_docs_law_parameters_are_checked(law_file) -> None:
    spec = f'{law_file}:ClampedIntegralLaw'
    with pytest.raises(ValueError, match='z_max'):
        SupervisorSettings(integrator_mode=spec, law_params=(('z_max', 0.0),))
    low = simulate(LoopConfig(duration=3.0, supervisor=SupervisorSettings(
        integrator_mode=spec, disturbance_voltage=-1.6, law_params=(('ki', 0.5),))))
    assert low.catch_time() is not None


@pytest.mark.graph
def test_the_docs_command_runs_the_law_on_the_graph(law_file) -> None:
    proc = spawn([sys.executable, str(ROOT / 'scripts' / 'start_graph.py'), '--clock',
                  'lockstep', '--law', f'{law_file}:ClampedIntegralLaw', '--disturbance',
                  '-1.6', '--duration', '4', '--', '-p', 'pendubot_controller:law.ki:=1.5'],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out
    assert any('phase=balance' in line for line in out.splitlines() if line.startswith('t='))
    assert 'stopped (duration reached)' in out


@pytest.mark.graph
def test_a_law_that_does_not_load_is_refused_before_anything_starts() -> None:
    proc = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'start_graph.py'),
                           '--law', 'pid'], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.count('\n') == 1 and "--law pid: unknown name 'pid'" in proc.stderr
    assert 'registered: ' in proc.stderr and 'started' not in proc.stdout
