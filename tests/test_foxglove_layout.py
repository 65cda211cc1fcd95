"""The Foxglove layout in docs/: up to date, and showing only topics the rig serves."""

from __future__ import annotations

import json
from pathlib import Path
import re

from pendubot_lab.recording.reading import resolve as resolve_topic
from pendubot_lab.recording.recorder import RECORDED_TOPICS
from pendubot_lab.tools.foxglove_layout import layout_json

DEFAULT_OUTPUT = Path(__file__).resolve().parents[1] / 'docs' / 'foxglove_layout.json'


def strings(node: object) -> list[str]:
    if isinstance(node, dict):
        return [s for k, v in node.items() for s in strings(k) + strings(v)]
    if isinstance(node, list):
        return [s for v in node for s in strings(v)]
    return [node] if isinstance(node, str) else []


def test_layout_file_is_the_generated_one() -> None:
    assert DEFAULT_OUTPUT.read_text() == layout_json(), \
        'docs/foxglove_layout.json is stale: run scripts/foxglove_layout.py'


def test_layout_shows_recorded_topics_and_the_live_scene() -> None:
    data = json.loads(Path(DEFAULT_OUTPUT).read_text())
    panels = {s for s in strings(data) if s in ('ThreeDee', 'Plot', 'DiagnosticsSummary',
                                                 'Parameters', 'Table')}
    assert panels == {'ThreeDee', 'Plot', 'DiagnosticsSummary', 'Parameters', 'Table'}
    used = {m.group(1) for s in strings(data) for m in [re.match(r'(/\w+)(\.|$)', s)] if m}
    recorded = {resolve_topic(t) for t, _ in RECORDED_TOPICS}
    assert used - recorded == {'/scene'}, 'a panel shows a topic a recording does not have'
    assert {'/true_state', '/joint_states', '/motor_voltage', '/controller_state',
            '/diagnostics'} <= used


def test_a_users_law_state_can_be_plotted_by_name() -> None:
    data = json.loads(layout_json(('eta',)))
    assert any('{key=="state.eta"}' in s for s in strings(data))
    assert not any('state.eta' in s for s in strings(json.loads(layout_json())))
