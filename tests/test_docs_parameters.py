"""The parameter tables a user reads (docs/interface.md) name every parameter with its default."""

from __future__ import annotations

import math
from pathlib import Path
import re

import pytest

from pendubot_controller import controller_node
from pendubot_msgs_py.node_params import ParamSpec
from pendubot_observer import observer_node
from pendubot_sim import sim_node

INTERFACE = Path(__file__).resolve().parents[1] / 'docs' / 'interface.md'
SPECS = [*sim_node.PARAMETERS, *observer_node.PARAMETERS, *controller_node.PARAMETERS]


def table_defaults() -> dict[str, str]:
    """parameter -> its default column in the tables of docs/interface.md."""
    rows = re.findall(r'^\| `(\w+)` \| ([^|]+) \|', INTERFACE.read_text(), flags=re.M)
    return {name: text.strip() for name, text in rows}


def read_default(text: str) -> object:
    """The value a table writes: `word`, true/false, [a, b], a number (pi allowed), with an
    optional remark in parentheses."""
    text = re.sub(r'\s*\(.*\)$', '', text).strip()
    if text.startswith('`'):
        return text.strip('`')
    if text in ('true', 'false'):
        return text == 'true'
    if text.startswith('['):
        return tuple(read_default(v) for v in text.strip('[]').split(','))
    return float(eval(text.replace('pi', 'math.pi'), {'math': math}))  # e.g. -pi/2


@pytest.mark.parametrize('spec', SPECS, ids=lambda s: s.name)
def test_every_parameter_is_in_the_docs_with_its_default(spec: ParamSpec) -> None:
    rows = table_defaults()
    assert spec.name in rows, f'{spec.name} is missing from docs/interface.md'
    written = read_default(rows[spec.name])
    if isinstance(spec.default, (bool, str)):
        assert written == spec.default
    elif isinstance(spec.default, tuple):
        assert written == pytest.approx(spec.default, rel=1e-3)
    else:
        assert written == pytest.approx(spec.default, rel=1e-3, abs=1e-12)
