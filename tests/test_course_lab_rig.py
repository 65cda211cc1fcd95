"""``lab rig --student ID``: the graph runs on the student's own rig, and its hidden values
(true th1..th5 and their scales, friction, encoder zeros) appear in no parameter
(``param_tool dump/get/describe`` give the nominal values), topic, log, status line or
recording metadata (docs/course/README.md)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
import math
import os
from pathlib import Path
import re
import subprocess
import sys
import threading

from mcap.reader import make_reader
import pytest
import yaml

from pendubot_lab.course.student_rig import DEMO_SECRET, StudentRig, student_rig
from pendubot_lab.recording.reading import read_messages
from pendubot_msgs_py.names import SIM_NODE

from testkit.processes import spawn, stop_group
from testkit.rig import REPO_ROOT
from testkit.waiting import read_until

pytestmark = [pytest.mark.graph, pytest.mark.slow]

LAB = REPO_ROOT / 'scripts' / 'lab.py'
PARAM_TOOL = REPO_ROOT / 'scripts' / 'param_tool.py'
STUDENT = 'ada'
#: How a leaked number would be written: in full, or to 6 or 5 significant digits.
FORMATS = (repr, lambda v: f'{v:.6g}', lambda v: f'{v:.5g}')
#: A number in a message's text.
NUMBER = re.compile(rb'-?\d+\.\d+(?:e-?\d+)?')


def hidden_values(rig: StudentRig) -> dict[str, float]:
    """name -> every value of ``rig`` the student must not be shown."""
    true = rig.params()
    values = {f'th_scale[{i}]': s for i, s in enumerate(rig.th_scale)}
    values |= {f'th{i}': float(getattr(true, f'th{i}')) for i in range(1, 6)}
    for name in ('viscous', 'coulomb', 'encoder_zero_offset'):
        values |= {f'{name}[{j}]': float(v) for j, v in enumerate(getattr(rig, name))}
    return values


def written_in(text: str, values: Mapping[str, float]) -> list[str]:
    """The names of ``values`` written in ``text`` in one of `FORMATS`."""
    return [name for name, v in values.items() if any(f(v) in text for f in FORMATS)]


def numbers_equal(numbers: Iterator[float], values: Mapping[str, float]) -> list[str]:
    """The names of ``values`` equal (to 1e-9) to one of ``numbers``."""
    found = set()
    for x in numbers:
        found |= {n for n, v in values.items() if math.isclose(x, v, rel_tol=1e-9)}
    return sorted(found)


def leaves(node: object) -> Iterator[float]:
    """Every number in a YAML document's tree."""
    if isinstance(node, dict):
        for value in node.values():
            yield from leaves(value)
    elif isinstance(node, list):
        for value in node:
            yield from leaves(value)
    elif isinstance(node, int | float) and not isinstance(node, bool):
        yield float(node)


def param_tool(*args: str) -> str:
    done = subprocess.run([sys.executable, str(PARAM_TOOL), '--timeout', '20', *args],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_a_running_lab_rig_shows_no_hidden_value(tmp_path: Path) -> None:
    rig = student_rig(STUDENT, DEMO_SECRET)
    hidden = hidden_values(rig)
    record = tmp_path / 'rig'
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / 'logs'))
    proc = spawn([sys.executable, str(LAB), 'rig', '--student', STUDENT, '--clock',
                  'lockstep', '--record', str(record)], stdout=subprocess.PIPE,
                 stderr=subprocess.STDOUT, text=True, bufsize=1, env=env)
    lines: list[str] = []
    try:
        lines += read_until(proc, 'lockstep loop closed', timeout=180)
        reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, '')),
                                  daemon=True)
        reader.start()
        dump = param_tool('dump')
        shown = {name: param_tool('get', SIM_NODE, name) + param_tool('describe', SIM_NODE, name)
                 for name in ('th_scale', 'viscous', 'coulomb', 'encoder_zero_offset_q1')}
    finally:
        stop_group(proc)
    reader.join(timeout=30)
    output = ''.join(lines)
    assert proc.returncode == 0, output[-3000:]

    # The parameters: nominal values only.
    params = yaml.safe_load(dump)
    sim = next(v['ros__parameters'] for k, v in params.items() if k.endswith(SIM_NODE))
    assert sim['th_scale'] == [1.0] * 5 and sim['viscous'] == [0.0, 0.0]
    assert sim['coulomb'] == [0.0, 0.0] and sim['encoder_zero_offset_q1'] == 0.0
    assert numbers_equal(leaves(params), hidden) == []
    assert written_in(dump + ''.join(shown.values()), hidden) == []
    assert '1.0, 1.0, 1.0, 1.0, 1.0' in shown['th_scale'], shown['th_scale']

    # The starter's output: status lines and the nodes' logs; the log files.
    assert any(line.startswith('t=') for line in lines), output[-2000:]  # status lines
    logs = ''.join(p.read_text(errors='replace') for p in (tmp_path / 'logs').rglob('*')
                   if p.is_file())
    assert written_in(output + logs, hidden) == []
    # The search finds what is printed on purpose: the student's target.
    assert written_in(output, {'target': rig.target_q1}) == ['target']

    # The recording: its metadata, the CSV's header, and the text topics' every number.
    metadata = (record / 'metadata.yaml').read_text()
    csv_header = record.with_suffix('.csv').read_text().partition('\n')[0]
    assert written_in(metadata + csv_header, hidden) == []
    text_topics = ('/diagnostics', '/controller_state')
    raw = [m.data for channel, _, m in read_messages(record) if channel.topic in text_topics]
    assert raw, 'no diagnostics recorded'
    numbers = (float(x) for data in raw for x in NUMBER.findall(data))
    assert numbers_equal(numbers, hidden) == []
    metadata_records = str(list(_mcap_metadata(record)))
    assert written_in(metadata_records, hidden) == []


def _mcap_metadata(record: Path) -> Iterator[dict[str, str]]:
    for file in sorted(record.glob('*.mcap')):
        with open(file, 'rb') as stream:
            for item in make_reader(stream).iter_metadata():
                yield dict(item.metadata)
