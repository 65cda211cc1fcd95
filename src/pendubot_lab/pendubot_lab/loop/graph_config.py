"""One run's configuration as the graph's node parameters.

A `LoopConfig` says everything about a run of the in-process loop; `node_parameters`
turns it into the ROS parameters of the three nodes that run the same samples on the
graph in lockstep. It is the only translation between the two, so the experiment's
graph runs, the ensembles on the graph and the tests that compare graph and in-process
runs all go through it.
"""

from __future__ import annotations

from dataclasses import asdict, replace

from pendubot_controller.settings import LAW_PREFIX
from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_model.model import NOMINAL
from pendubot_msgs_py.names import CONTROLLER_NODE, OBSERVER_NODE, SIM_NODE

NodeParameters = dict[str, dict[str, object]]


def node_parameters(config: LoopConfig) -> NodeParameters:
    """node name -> {parameter: value} that run ``config`` on the graph.

    Sim: rate, encoder resolution, start angles, encoder zero, voltage limit, hidden
    torque and every rig effect; observer: epsilon; controller: every supervisor setting, the
    law's own parameters as ``law.<name>`` and the rate. The duration is the caller's (the
    graph runs until stopped), and so is a controller of one's own (``controller``): on the
    graph that is a program in place of the controller node
    (`launcher.GraphOptions.controller_command`, e.g. `controller_host`), which gets none of
    these controller parameters. ValueError for what only
    the in-process loop can do: exact angles (``counts_per_rev=None``), ideal velocities
    (``epsilon=None``), a start with nonzero velocities, or a true arm that differs from
    the nominal one other than by ``th_scale`` and the voltage limit.
    """
    if config.counts_per_rev is None:
        raise ValueError('exact angles (counts_per_rev=None) exist only in-process')
    if config.epsilon is None:
        raise ValueError('ideal velocities (epsilon=None) exist only in-process')
    if config.x0[1] != 0.0 or config.x0[3] != 0.0:
        raise ValueError(f'the sim starts at rest; x0 has velocities {config.x0[1::2]}')
    if replace(config.plant, voltage_limit=NOMINAL.voltage_limit) != NOMINAL:
        raise ValueError('the sim arm differs from the nominal one only by th_scale and '
                         'voltage_limit')
    sim: dict[str, object] = {
        'rate_hz': float(config.rate_hz),
        'encoder_counts_per_rev': int(config.counts_per_rev),
        'initial_q1': float(config.x0[0]),
        'initial_q2': float(config.x0[2]),
        'encoder_zero_offset_q1': float(config.encoder_zero_offset[0]),
        'encoder_zero_offset_q2': float(config.encoder_zero_offset[1]),
        'voltage_limit': float(config.plant.voltage_limit),
        'hidden_torque': float(config.hidden_torque),
        **asdict(config.rig),
    }
    controller = asdict(config.supervisor)
    controller.update({LAW_PREFIX + name: value for name, value in controller.pop('law_params')})
    controller['rate_hz'] = float(config.rate_hz)
    return {SIM_NODE: sim,
            OBSERVER_NODE: {'epsilon': float(config.epsilon)},
            CONTROLLER_NODE: controller}
