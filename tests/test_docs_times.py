"""The times the docs give for their commands: each is one that scripts/docs_times.py
measures, written where its list says, measured on 2 cores and saying so; the table of its
last run is quoted in docs/timings.md."""

from __future__ import annotations

import importlib.util
from pathlib import Path
import re
import sys
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md')),
        *sorted((ROOT / 'examples').glob('*/README.md'))]


def load_docs_times() -> ModuleType:
    spec = importlib.util.spec_from_file_location('docs_times', ROOT / 'scripts' / 'docs_times.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules['docs_times'] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


DOCS_TIMES = load_docs_times()
TIMED = DOCS_TIMES.TIMED


def as_read(text: str) -> str:
    """The doc with each line continued by a backslash joined to the next."""
    return re.sub(r'\s*\\\n\s*', ' ', text)


def anchor_at(text: str, anchor: str) -> int:
    """Where ``anchor`` stands in the doc: a code line that is the command (before its
    comment), else a span in backticks; -1 if nowhere."""
    start = 0
    for line in text.splitlines(keepends=True):
        if ' '.join(line.split(' #')[0].split()) == anchor:
            return start
        start += len(line)
    return text.find(f'`{anchor}`')


@pytest.mark.parametrize('timed', TIMED, ids=lambda t: t.name)
def test_the_time_is_written_where_the_list_says(timed) -> None:
    text = as_read((ROOT / timed.doc).read_text())
    at = anchor_at(text, timed.anchor)
    assert at >= 0, f'{timed.doc} does not show {timed.anchor!r}'
    assert timed.stated in text[at:at + DOCS_TIMES.NEAR], (
        f'{timed.doc}: no {timed.stated!r} after {timed.anchor!r}')


@pytest.mark.parametrize('timed', TIMED, ids=lambda t: t.name)
def test_a_stated_time_says_it_is_of_2_cores(timed) -> None:
    assert timed.stated.endswith('on 2 cores'), timed.stated
    assert timed.low <= timed.high


def test_no_doc_times_a_command_without_saying_on_what() -> None:
    """'took 2 min here' says nothing of the machine; a stated time says '2 cores'."""
    vague = re.compile(r'\b\d+(\.\d+)? ?(s|min|minutes|ms) here\b')
    found = [f'{doc.name}: {m.group(0)}' for doc in DOCS for m in vague.finditer(doc.read_text())]
    assert not found


def test_the_measured_table_is_quoted() -> None:
    """docs/timings.md holds the table of a run: a row per time, with what it stated."""
    text = (ROOT / 'docs' / 'timings.md').read_text()
    for timed in TIMED:
        row = next((line for line in text.splitlines()
                    if line.startswith(f'| `{timed.anchor}`')), '')
        assert f'| {timed.doc} | {timed.stated} |' in row, f'no row for {timed.name}'


def test_a_command_runs_from_the_checkout_wherever_it_is_run() -> None:
    command = DOCS_TIMES.from_checkout(
        ".venv/bin/python scripts/experiment.py --output out/own "
        "--controller-command 'python docs/examples/own_controller.py'", Path('/tree'))
    assert command == (f"{ROOT}/.venv/bin/python /tree/scripts/experiment.py --output out/own "
                       "--controller-command 'python /tree/docs/examples/own_controller.py'")
