"""pendubot_sim: the simulated arm, its amplifier and encoders as a ROS 2 node.

Publishes ``encoders`` (quantised angles, the voltage applied over the interval that ended
at the sample, stamp = sample time), ``true_state`` (built only while someone subscribes),
``view/true_state`` (the same samples thinned out for viewers, see
pendubot_msgs_py.view_feed) and, in lockstep, ``/clock``; subscribes ``motor_voltage`` (the
loop's messages are taken and sent as serialized bytes, see pendubot_msgs_py.wire). Its
``/diagnostics`` report the loop latency, ``encoders`` publish to the arrival of the
answering command, median and 99th percentile over the last second
(pendubot_sim.loop_latency).

- ``realtime``: a timer at ``rate_hz`` steps the arm with the last command held (0 V once
  no command came for ``command_timeout`` of sample time), like the hardware's D/A card.
  With ``wait_for_true_state_subscribers`` (the starter sets 1, for its status line) the
  first sample waits until the loop can be closed and those subscribers are there.
- ``lockstep``: once ``encoders`` has a subscriber and ``motor_voltage`` a publisher, the
  sim publishes sample 0; every ``motor_voltage`` message is applied over [t_k, t_k+1] and
  answered with sample k+1. Once the loop has answered, an answer missing for
  ``lockstep_timeout`` (wall clock) is replaced by 0 V with a warning, so the loop never
  freezes; before the first answer the sim waits longer, ``lockstep_start_timeout`` (and
  says so every 5 s). Recorders that report on ``recorder_progress`` hold the loop back
  (pendubot_sim.recorder_gate): the sim runs at most ``recorder_window`` steps ahead of the
  slowest (an answer that would take it further is applied once that recorder has caught
  up), so a lockstep recording is complete at any load; step 0 waits for
  ``wait_for_recorders`` of them. A recorder that leaves (its publisher is gone) is dropped
  at once, one silent for ``recorder_timeout`` (wall clock) while the loop waits for it
  with a warning.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
import sys
import time
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from pendubot_model.model import HANGING, NOMINAL, PendubotParams
from pendubot_model.run_defaults import (
    ENCODER_COUNTS_PER_REV,
    ENCODER_COUNTS_RANGE,
    SAMPLE_RATE_HZ,
    SAMPLE_RATE_RANGE_HZ,
    sample_period_ns,
)
from pendubot_msgs_py.diagnostics import Diagnostics, RejectCounter
from pendubot_msgs_py.names import (
    CLOCK_TOPIC,
    ENCODERS_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    RECORDER_PROGRESS_TOPIC,
    SIM_NODE,
    TRUE_STATE_TOPIC,
    VIEW_TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.node_params import ParameterBank, ParamSpec, ParamValue
from pendubot_msgs_py.node_tools import spin_node
from pendubot_msgs_py.qos import (
    LOOP_QOS,
    LOOP_WRITER_QOS,
    MAX_RECORDER_WINDOW,
    RECORD_QOS,
    RECORDER_PROGRESS_QOS,
)
from pendubot_msgs_py.stamps import stamp_to_ns
from pendubot_msgs_py.validation import MessageError
from pendubot_msgs_py.view_feed import ViewFeed
from pendubot_msgs_py.wire import (
    decode_voltage,
    encode_clock,
    encode_encoders,
    encode_joint_states,
)
from pendubot_sim.effects import RIG_DEFAULTS, RIG_SPECS, PlantEffects, build_rig
from pendubot_sim.encoders import Encoders
from pendubot_sim.loop_latency import LatencyWindow
from pendubot_sim.plant import Plant
from pendubot_sim.recorder_gate import RecorderGate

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


class SimTimeError(ValueError):
    """The sim was started with ``use_sim_time``: it is the source of simulated time."""


SIM_TIME_REFUSED = (
    'use_sim_time:=true is refused: the sim is where simulated time comes from (in lockstep '
    'it publishes /clock itself), so it would wait for ever for a /clock nobody else '
    'publishes. Start it without use_sim_time; for simulated time use '
    '-p clock_mode:=lockstep (scripts/start_graph.py --clock lockstep), which the observer '
    'and controller follow with use_sim_time.')


class PendubotSim(Node):
    """The arm: integrates the model and samples it, in real time or in lockstep."""

    def __init__(self, **node_kw: Any) -> None:
        """node_kw: keyword arguments of rclpy's Node (e.g. context, parameter_overrides).

        Raises SimTimeError if ``use_sim_time`` is true.
        """
        super().__init__(SIM_NODE, **node_kw)
        if self.get_parameter('use_sim_time').value:
            self.destroy_node()
            raise SimTimeError(SIM_TIME_REFUSED)
        self.ros_params = ParameterBank(self, PARAMETERS, validate_rig, self._apply)
        p = self.ros_params
        self.lockstep = p['clock_mode'] == 'lockstep'
        x0 = (p.number('initial_q1'), 0.0, p.number('initial_q2'), 0.0)
        true_params, effects = rig_from_parameters(p.values)
        self.plant = Plant(true_params, x0, p.number('hidden_torque'), effects)
        self.encoders = Encoders(p.integer('encoder_counts_per_rev'),
                                 (x0[0] + p.number('encoder_zero_offset_q1'),
                                  x0[2] + p.number('encoder_zero_offset_q2')))
        self.rejects = RejectCounter(self)
        self.diagnostics = Diagnostics(self)
        self.encoders_pub = self.create_publisher(JointState, ENCODERS_TOPIC,
                                                  LOOP_WRITER_QOS)
        self.true_state_pub = self.create_publisher(JointState, TRUE_STATE_TOPIC, RECORD_QOS)
        self.view_feed = ViewFeed(self, JointState, VIEW_TRUE_STATE_TOPIC)
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, 10) if self.lockstep \
            else None
        self.voltage_sub = self.create_subscription(Float64, MOTOR_VOLTAGE_TOPIC,
                                                    self._on_voltage, LOOP_QOS, raw=True)
        self.k = 0
        self.t_ns = 0
        self.applied = 0.0       # voltage applied over the interval ending at sample k
        self.command = 0.0       # realtime: last command received
        self.started = False
        self.late_samples = 0
        self.watchdog_events = 0
        self.unexpected_commands = 0
        self._commands_since_tick = 0
        self._last_command_stamp: int | None = None  # realtime: last command's sample time [ns]
        self._timed_out = False
        self._sent_time: int | None = None
        self._next_start_warning = 5.0
        self.latency = LatencyWindow()
        self.recorder_gate = RecorderGate(p.integer('recorder_window'))  # lockstep: recorders
        if self.lockstep:
            self._progress_sub = self.create_subscription(
                Header, RECORDER_PROGRESS_TOPIC, self._on_progress, RECORDER_PROGRESS_QOS)
            self._start_timer = self.create_timer(0.02, self._try_start)
            self._watchdog = self.create_timer(0.02, self._check_answer)
        else:
            self._sample_timer = self.create_timer(self._dt_ns() * 1e-9, self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"{p['clock_mode']} at {p['rate_hz']:g} Hz, {p['encoder_counts_per_rev']} "
            f'counts/rev, start at q = ({x0[0]:.4f}, {x0[2]:.4f}) rad')

    def _dt_ns(self) -> int:
        return sample_period_ns(self.ros_params.number('rate_hz'))

    # ------------------------------------------------------------------ parameters
    def _apply(self, changes: Mapping[str, ParamValue]) -> None:
        p = self.ros_params
        if 'voltage_limit' in changes:
            self.plant.params = self.plant.params.with_changes(voltage_limit=p['voltage_limit'])
        if 'hidden_torque' in changes:
            self.plant.set_hidden_torque(p.number('hidden_torque'))
        if 'encoder_counts_per_rev' in changes:
            self.encoders = Encoders(p.integer('encoder_counts_per_rev'), self.encoders.initial)
        if 'rate_hz' in changes and not self.lockstep:
            self._sample_timer.cancel()
            self.destroy_timer(self._sample_timer)
            self._sample_timer = self.create_timer(self._dt_ns() * 1e-9, self._tick)

    # ------------------------------------------------------------------ sampling
    def _publish_sample(self) -> None:
        """Publish sample k: ``encoders`` first (the loop waits for it), then ``/clock``,
        ``true_state`` and ``view/true_state`` (each only if someone listens)."""
        x = self.plant.x
        msg = encode_encoders(self.t_ns, self.encoders.read(x[0], x[2]), self.applied)
        self.latency.published(time.monotonic_ns())
        self.encoders_pub.publish(msg)
        if self.clock_pub is not None:
            self.clock_pub.publish(encode_clock(self.t_ns))
        state = None
        if self.true_state_pub.get_subscription_count() > 0:  # nobody listening: not built
            state = encode_joint_states(self.t_ns, x)
            self.true_state_pub.publish(state)
        if self.view_feed.due():
            self.view_feed.publish(encode_joint_states(self.t_ns, x) if state is None else state)

    def _advance(self, command: float) -> None:
        dt_ns = self._dt_ns()
        self.applied = self.plant.step(command, dt_ns * 1e-9)
        self.k += 1
        self.t_ns += dt_ns
        self._publish_sample()

    def _tick(self) -> None:
        """Realtime: one sample period has passed on the node clock."""
        now = self.get_clock().now().nanoseconds
        if not self.started:
            if (self.ros_params.integer('wait_for_true_state_subscribers')
                    and not self._watched_loop_closed()):
                return  # the arm's time starts when the loop and its watchers can see it
            self.started = True
            self.t_ns = now
            self._publish_sample()
            return
        if self._last_command_stamp is not None:
            if self._commands_since_tick == 0:
                self.late_samples += 1
            # Measured in sample time, not on the wall clock: when this process itself was
            # held up, the arm's time stood still with it, and the commands that came
            # meanwhile may still be queued behind this tick.
            timeout = self.ros_params.number('command_timeout')
            if self.t_ns - self._last_command_stamp > timeout * 1e9:
                if not self._timed_out:
                    self._timed_out = True
                    self.watchdog_events += 1
                    self.get_logger().warning(
                        f'no motor_voltage for {timeout:g} s: '
                        'applying 0 V until commands resume')
                self.command = 0.0
                self.latency.forget_unanswered()
        self._commands_since_tick = 0
        self._advance(self.command)

    def _watched_loop_closed(self) -> bool:
        """The loop can be closed (``encoders`` has a subscriber, ``motor_voltage`` a
        publisher) and ``true_state`` has the subscribers waited for."""
        return (self.encoders_pub.get_subscription_count() > 0
                and self.voltage_sub.get_publisher_count() > 0
                and self.true_state_pub.get_subscription_count()
                >= self.ros_params.integer('wait_for_true_state_subscribers'))

    def _try_start(self) -> None:
        """Lockstep: start once the loop can be closed."""
        ready = (self._watched_loop_closed()
                 and len(self.recorder_gate) >= self.ros_params.integer('wait_for_recorders'))
        if not ready:
            return
        self._start_timer.cancel()
        self.started = True
        self.get_logger().info('lockstep loop closed: publishing step 0')
        self._sent_time = self.get_clock().now().nanoseconds
        self._publish_sample()

    def _check_answer(self) -> None:
        """Lockstep watchdog: never wait for ever for an answer.

        Step 0 is waited for much longer (``lockstep_start_timeout``): until it is answered
        the loop is still being discovered (a slow start must not turn step 0 into 0 V and
        break determinism), but a loop that never answers it (e.g. a restarted sim whose
        earlier clock the others still follow) must not freeze the sim either.
        """
        if self.recorder_gate.held is not None:
            self._check_recorders()
            return
        if not self.started or self._sent_time is None:
            return
        waited = (self.get_clock().now().nanoseconds - self._sent_time) * 1e-9
        timeout = self.ros_params.number('lockstep_timeout')
        if self.k == 0:
            timeout = self.ros_params.number('lockstep_start_timeout')
            if waited > self._next_start_warning and waited <= timeout:
                self._next_start_warning += 5.0
                self.get_logger().warning(
                    f'step 0 published {waited:.0f} s ago and not answered yet: is a '
                    'controller answering joint_states?')
        if waited > timeout:
            self.watchdog_events += 1
            self.get_logger().warning(
                f'no motor_voltage answer to step {self.k} within {waited:.2f} s: '
                'applying 0 V and going on')
            self._step_lockstep(0.0)

    def _step_lockstep(self, command: float) -> None:
        if not self.recorder_gate.admit(command, self.t_ns):  # a recorder is too far behind
            return
        self._advance(command)
        self._sent_time = self.get_clock().now().nanoseconds

    def _release_held(self) -> None:
        """Step with the answer held for a slow recorder once the recorders allow it."""
        command = self.recorder_gate.release(self.t_ns)
        if command is not None:
            self._step_lockstep(command)

    # ------------------------------------------------------------------ recorders
    def _on_progress(self, msg: Header) -> None:
        """A recorder's report: every message up to sample time ``msg.stamp`` recorded."""
        stamp = None if msg.stamp.sec < 0 else stamp_to_ns(msg.stamp)
        try:
            joined = self.recorder_gate.report(msg.frame_id, stamp, self.t_ns, time.monotonic(),
                                               self._dt_ns())
        except ValueError as err:
            self.rejects.reject(RECORDER_PROGRESS_TOPIC, str(err))
            return
        if joined:
            self.get_logger().info(f'recorder {msg.frame_id} joined at step {self.k}')
        self._release_held()

    def _check_recorders(self) -> None:
        """While the loop waits for a recorder: drop recorders that left or went silent."""
        for gone in self.recorder_gate.sweep(self._progress_sub.get_publisher_count(),
                                             time.monotonic(),
                                             self.ros_params.number('recorder_timeout'),
                                             self._dt_ns()):
            if gone.left:
                self.get_logger().info(f'recorder {gone.name} left at step {self.k}')
            else:
                self.get_logger().warning(f'recorder {gone.name} dropped at step {self.k}: it '
                                          f'reported nothing for {gone.silent_s:.1f} s')
        self._release_held()

    def _on_voltage(self, data: bytes) -> None:
        """data: a serialized ``motor_voltage`` message."""
        arrival_ns = time.monotonic_ns()
        try:
            command = decode_voltage(data)
            if abs(command) > self.ros_params.number('max_command'):
                raise MessageError(f"|{command:g}| V exceeds max_command "
                                   f"{self.ros_params['max_command']:g} V")
        except MessageError as err:
            self.rejects.reject(MOTOR_VOLTAGE_TOPIC, str(err))
            return
        self.latency.answered(arrival_ns)
        if self.lockstep:
            if not self.started:
                self.unexpected_commands += 1
                return
            self._step_lockstep(command)
            return
        self.command = command
        self._commands_since_tick += 1
        self._last_command_stamp = self.t_ns
        if self._timed_out:
            self._timed_out = False
            self.get_logger().info('motor_voltage resumed')

    def _publish_diagnostics(self) -> None:
        x = self.plant.x
        self.diagnostics.publish(
            'running' if self.started else 'waiting for the loop',
            {'clock_mode': self.ros_params['clock_mode'], 'step': self.k,
             'sim_time_s': self.t_ns * 1e-9, 'q1': x[0], 'q2': x[2],
             'applied_voltage': self.applied, 'late_samples': self.late_samples,
             'watchdog_events': self.watchdog_events, **self.latency.take(),
             'recorders': len(self.recorder_gate), 'recorder_holds': self.recorder_gate.holds,
             'recorders_dropped': self.recorder_gate.dropped,
             **self.rejects.as_values()})


def main(args: list[str] | None = None) -> None:
    try:
        spin_node(PendubotSim, args)
    except SimTimeError as err:
        print(f'[{SIM_NODE}] error: {err}', file=sys.stderr, flush=True)
        sys.exit(2)


if __name__ == '__main__':
    main()
