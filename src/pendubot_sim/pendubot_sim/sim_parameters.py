"""The sim node's parameters (its `ParamSpec` list) and the true arm they describe.

`PARAMETERS` is the one declaration of what the sim accepts (the node declares it, the
starter and the tools check options against it); `rig_from_parameters` builds the true arm
and its effects from a set of values, `validate_rig` refuses a set that makes no arm.
"""

from __future__ import annotations

from collections.abc import Mapping
import math

from pendubot_model.model import HANGING, NOMINAL, PendubotParams
from pendubot_model.run_defaults import (
    ENCODER_COUNTS_PER_REV,
    ENCODER_COUNTS_RANGE,
    SAMPLE_RATE_HZ,
    SAMPLE_RATE_RANGE_HZ,
)
from pendubot_msgs_py.node_params import ParamSpec, ParamValue
from pendubot_msgs_py.qos import MAX_RECORDER_WINDOW
from pendubot_sim.effects import RIG_DEFAULTS, RIG_SPECS, PlantEffects, build_rig

PARAMETERS = [
    ParamSpec('clock_mode', 'realtime', 'realtime: wall-clock sampling with zero-order hold; '
              'lockstep: one step per motor_voltage answer, /clock published',
              choices=('realtime', 'lockstep'), read_only=True),
    ParamSpec('rate_hz', SAMPLE_RATE_HZ, 'sample rate of encoders and amplifier [Hz]',
              float_range=SAMPLE_RATE_RANGE_HZ),
    ParamSpec('encoder_counts_per_rev', ENCODER_COUNTS_PER_REV,
              'encoder resolution [counts/rev]', int_range=ENCODER_COUNTS_RANGE),
    ParamSpec('initial_q1', HANGING[0], 'link 1 angle at power-up [rad] (encoder zero)',
              float_range=(-2 * math.pi, 2 * math.pi), read_only=True),
    ParamSpec('initial_q2', HANGING[1], 'link 2 angle at power-up [rad] (encoder zero)',
              float_range=(-2 * math.pi, 2 * math.pi), read_only=True),
    ParamSpec('encoder_zero_offset_q1', 0.0, "link 1 encoder's zero relative to initial_q1 "
              '[rad]: the angle read as zero counts is initial_q1 + this (where within a '
              'count the code disk sat at power-up)', float_range=(-0.1, 0.1), read_only=True),
    ParamSpec('encoder_zero_offset_q2', 0.0, "link 2 encoder's zero relative to initial_q2 "
              '[rad]', float_range=(-0.1, 0.1), read_only=True),
    ParamSpec('voltage_limit', NOMINAL.voltage_limit, 'amplifier saturation [V]',
              float_range=(0.1, 100.0)),
    ParamSpec('max_command', 1000.0, 'commands beyond +/- this [V] are refused as nonsense '
              '(commands up to it are clipped by the amplifier)', float_range=(1.0, 1e6)),
    ParamSpec('command_timeout', 0.05, 'realtime: apply 0 V when no command came for this '
              'long [s]', float_range=(0.001, 60.0)),
    ParamSpec('lockstep_timeout', 2.0, 'lockstep: wall-clock wait for an answer before '
              'applying 0 V and going on [s]', float_range=(0.01, 3600.0)),
    ParamSpec('lockstep_start_timeout', 60.0, 'lockstep: wall-clock wait for the answer to '
              'step 0 (the loop may still be being discovered) before applying 0 V and going '
              'on [s]', float_range=(0.01, 3600.0)),
    ParamSpec('hidden_torque', 0.0, 'plant-side torque disturbance at the motor, unknown to '
              'the observer and controller [V]', float_range=(-20.0, 20.0)),
    # Rig effects (pendubot_sim.effects; all off by default, the thesis model), fixed at
    # start-up: docs/plant-effects.md gives units, plausible ranges and sources.
    *RIG_SPECS,
    ParamSpec('wait_for_true_state_subscribers', 0, 'wait for this many true_state '
              'subscribers before step 0 (monitors count too; for recorders use '
              'wait_for_recorders); in realtime, with any, for the loop to be closed too',
              int_range=(0, 100), read_only=True),
    ParamSpec('wait_for_recorders', 0, 'lockstep: wait for this many recorders reporting on '
              'recorder_progress before step 0 (monitors do not count)', int_range=(0, 100),
              read_only=True),
    ParamSpec('recorder_window', 100, 'lockstep: run at most this many steps ahead of the '
              'slowest recorder [steps]', int_range=(16, MAX_RECORDER_WINDOW), read_only=True),
    ParamSpec('recorder_timeout', 10.0, 'lockstep: a recorder that the loop waits for and that '
              'reports nothing for this long (wall clock) is dropped with a warning [s]',
              float_range=(0.1, 3600.0)),
]


def rig_from_parameters(values: Mapping[str, ParamValue]) -> tuple[PendubotParams,
                                                                   PlantEffects]:
    """The true arm and its effects from the sim's parameter values (ValueError if bad)."""
    return build_rig(NOMINAL.with_changes(voltage_limit=values['voltage_limit']),
                     {name: values[name] for name in RIG_DEFAULTS})


def validate_rig(values: Mapping[str, ParamValue]) -> None:
    """Refuse parameter values that make no arm (e.g. th_scale breaking D > 0)."""
    rig_from_parameters(values)
