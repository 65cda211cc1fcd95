"""Write the Foxglove layout of the rig (docs/foxglove_layout.json) with foxglove-sdk.

One layout for a live rig (scripts/view.py, start_graph.py --view) and for a recording (a
bag directory opened in Foxglove): the 3D scene of the arm (live view only: the view draws
it), plots of q1 and q2 true and estimated, of the voltage, u_law and the balance law's
states (sigma, zeta and any ``--state NAME`` of a law of one's own, docs/controllers.md),
a table of the newest controller_state (phase, law and every state it reports), the
/diagnostics summary and the parameters (the balance law's ``law.*`` ones included).
Topics are those of a rig in the root namespace.

    scripts/foxglove_layout.py [--output docs/foxglove_layout.json] [--state NAME ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

import foxglove.layouts as fl

from pendubot_lab.view.scene import SCENE_FRAME
from pendubot_msgs_py.controller_state import STATE_PREFIX

DEFAULT_OUTPUT = Path('docs') / 'foxglove_layout.json'


def controller_value(key: str) -> str:
    """Message path of one controller_state value (a DiagnosticStatus KeyValue)."""
    return f'/controller_state.values[:]{{key=="{key}"}}.value'


def series(*paths: tuple[str, str]) -> list[fl.PlotSeries]:
    return [fl.PlotSeries(value=value, label=label) for value, label in paths]


def layout(states: tuple[str, ...] = ()) -> fl.Layout:
    """The layout; ``states``: names of a user's law's states to plot beside sigma, zeta."""
    angles = fl.PlotPanel(title='q1, q2 [rad]: true and estimated', config=fl.PlotConfig(
        paths=series(('/true_state.position[0]', 'q1'), ('/joint_states.position[0]', 'q1 hat'),
                     ('/true_state.position[1]', 'q2'), ('/joint_states.position[1]', 'q2 hat'))))
    voltage = fl.PlotPanel(title='voltage, u_law [V], law states', config=fl.PlotConfig(
        paths=series(('/motor_voltage.data', 'voltage'), (controller_value('u_law'), 'u_law'),
                     (controller_value('sigma'), 'sigma'), (controller_value('zeta'), 'zeta'),
                     *((controller_value(STATE_PREFIX + n), n) for n in states))))
    controller = fl.TablePanel(title='controller_state: phase, law, states',
                               config=fl.TableConfig(topic_path='/controller_state.values'))
    scene = fl.ThreeDeePanel(title='arm (true: blue, estimate: orange)', config=fl.ThreeDeeConfig(
        fixed_frame=SCENE_FRAME, topics={'/scene': fl.BaseRendererSceneUpdateTopicSettings(
            visible=True)}))
    diagnostics = fl.DiagnosticsSummaryPanel(config=fl.DiagnosticsSummaryConfig(
        topic_to_render='/diagnostics'))
    right = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=angles), fl.SplitItem(content=voltage),
        fl.SplitItem(proportion=0.6, content=controller)])
    left = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=2, content=scene), fl.SplitItem(content=diagnostics),
        fl.SplitItem(content=fl.ParametersPanel())])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(content=left), fl.SplitItem(proportion=1.5, content=right)]))


def layout_json(states: tuple[str, ...] = ()) -> str:
    return json.dumps(json.loads(layout(states).to_json()), indent=2, sort_keys=True) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--output', type=Path, default=DEFAULT_OUTPUT,
                        help=f'file to write (default {DEFAULT_OUTPUT.name} in docs/)')
    parser.add_argument('--state', action='append', default=[], metavar='NAME',
                        help="plot this state of a user's balance law too (repeatable)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    args.output.write_text(layout_json(tuple(args.state)))
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
