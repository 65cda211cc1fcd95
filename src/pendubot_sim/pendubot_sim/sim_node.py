"""pendubot_sim: the simulated arm, its amplifier and encoders as a ROS 2 node.

Publishes ``encoders`` (quantised angles, the voltage applied over the interval that ended
at the sample, stamp = sample time), ``true_state`` (built only while someone subscribes),
``view/true_state`` (the same samples thinned out for viewers, see
pendubot_msgs_py.view_feed) and, in lockstep, ``/clock``; subscribes ``motor_voltage`` (the
loop's messages are taken and sent as serialized bytes, see pendubot_msgs_py.wire). Its
``/diagnostics`` report the loop latency, ``encoders`` publish to the arrival of the
answering command, median and 99th percentile over the last second
(pendubot_sim.loop_latency). It publishes the arm's URDF once on ``robot_description``
(transient local; the nominal arm, pendubot_model.urdf) and serves ``~/reset``
(``std_srvs/Trigger``, pendubot_sim.reset_request): the arm at rest in its initial state,
with the same encoder zeros, at the next step, in either clock; time runs on.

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
import os
import sys
import time
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, String
from std_srvs.srv import Trigger

from pendubot_model.run_defaults import sample_period_ns
from pendubot_model.urdf import urdf_text
from pendubot_msgs_py.diagnostics import Diagnostics, RejectCounter
from pendubot_msgs_py.names import (
    CLOCK_TOPIC,
    ENCODERS_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    RECORDER_PROGRESS_TOPIC,
    RESET_SERVICE,
    ROBOT_DESCRIPTION_TOPIC,
    SIM_NODE,
    TRUE_STATE_TOPIC,
    VIEW_TRUE_STATE_TOPIC,
)
from pendubot_msgs_py.node_params import ParameterBank, ParamValue
from pendubot_msgs_py.node_tools import StopFlag, spin_node
from pendubot_msgs_py.qos import (
    LOOP_QOS,
    LOOP_WRITER_QOS,
    RECORD_QOS,
    RECORDER_PROGRESS_QOS,
    ROBOT_DESCRIPTION_QOS,
)
from pendubot_msgs_py.quick_log import QuickLog
from pendubot_msgs_py.record_feed import RecordFeed
from pendubot_msgs_py.stamps import stamp_to_ns
from pendubot_msgs_py.validation import MessageError
from pendubot_msgs_py.view_feed import ViewFeed
from pendubot_msgs_py.wire import (
    decode_voltage,
    encode_clock,
    encode_encoders,
    encode_joint_states,
)
from pendubot_sim.encoders import Encoders
from pendubot_sim.hidden_rig import from_environment
from pendubot_sim.loop_latency import LatencyWindow
from pendubot_sim.plant import Plant
from pendubot_sim.recorder_gate import RecorderGate
from pendubot_sim.reset_request import ResetRequests
from pendubot_sim.sim_parameters import PARAMETERS, rig_from_parameters, validate_rig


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
        self.x0 = x0 = (p.number('initial_q1'), 0.0, p.number('initial_q2'), 0.0)
        # a course rig's hidden settings (pendubot_sim.hidden_rig) act; the parameters keep
        # their values
        hidden = from_environment(os.environ)
        true_params, effects = rig_from_parameters({**p.values, **hidden.rig})
        self.plant = Plant(true_params, x0, p.number('hidden_torque'), effects)
        zero = hidden.encoder_zero
        self.encoders = Encoders(p.integer('encoder_counts_per_rev'),
                                 (x0[0] + p.number('encoder_zero_offset_q1') + zero[0],
                                  x0[2] + p.number('encoder_zero_offset_q2') + zero[1]))
        self.rejects = RejectCounter(self)
        self.log = QuickLog(self.get_logger())  # the sample path's lines (quick_log)
        self.diagnostics = Diagnostics(self)
        self.encoders_pub = self.create_publisher(JointState, ENCODERS_TOPIC,
                                                  LOOP_WRITER_QOS)
        self.true_state_pub = self.create_publisher(JointState, TRUE_STATE_TOPIC, RECORD_QOS)
        self.view_feed = ViewFeed(self, JointState, VIEW_TRUE_STATE_TOPIC)
        self.record_feed = RecordFeed(self)  # encoders and true_state for lockstep recorders
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, 10) if self.lockstep \
            else None
        self.voltage_sub = self.create_subscription(Float64, MOTOR_VOLTAGE_TOPIC,
                                                    self._on_voltage, LOOP_QOS, raw=True)
        # the nominal arm, not the true one: a rig's hidden parameters stay hidden
        self.create_publisher(String, ROBOT_DESCRIPTION_TOPIC, ROBOT_DESCRIPTION_QOS).publish(
            String(data=urdf_text()))
        self.resets = ResetRequests()
        self.stopping = StopFlag()
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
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
        ``true_state`` and ``view/true_state`` (each only if someone listens; a recorder on
        ``record_feed`` gets both sample topics there too)."""
        x = self.plant.x
        msg = encode_encoders(self.t_ns, self.encoders.read(x[0], x[2]), self.applied)
        recorded = self.record_feed.active()
        self.latency.published(time.monotonic_ns())
        self.encoders_pub.publish(msg)
        if self.clock_pub is not None:
            self.clock_pub.publish(encode_clock(self.t_ns))
        self.record_feed.published(ENCODERS_TOPIC, msg, self.t_ns, recorded)
        state = None
        if recorded or self.true_state_pub.get_subscription_count() > 0:  # else not built
            state = encode_joint_states(self.t_ns, x)
            self.true_state_pub.publish(state)
            self.record_feed.published(TRUE_STATE_TOPIC, state, self.t_ns, recorded)
        if self.view_feed.due():
            self.view_feed.publish(encode_joint_states(self.t_ns, x) if state is None else state)

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        """The reset service: the arm at rest in its initial state at the next step."""
        response.success, response.message = self.resets.request(self.stopping())
        if response.success:
            self.get_logger().info(f'reset requested at step {self.k}: {response.message}')
        return response

    def _advance(self, command: float) -> None:
        dt_ns = self._dt_ns()
        if self.resets.take():  # the interval ends with the arm at rest, nothing applied
            self.plant.restart(self.x0)
            self.applied = 0.0
        else:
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
                    self.log.warning(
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
                self.log.warning(
                    f'step 0 published {waited:.0f} s ago and not answered yet: is a '
                    'controller answering joint_states?')
        if waited > timeout:
            self.watchdog_events += 1
            self.log.warning(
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
            self.log.info(f'recorder {msg.frame_id} joined at step {self.k}')
        self._release_held()

    def _check_recorders(self) -> None:
        """While the loop waits for a recorder: drop recorders that left or went silent."""
        for gone in self.recorder_gate.sweep(self._progress_sub.get_publisher_count(),
                                             time.monotonic(),
                                             self.ros_params.number('recorder_timeout'),
                                             self._dt_ns()):
            if gone.left:
                self.log.info(f'recorder {gone.name} left at step {self.k}')
            else:
                self.log.warning(f'recorder {gone.name} dropped at step {self.k}: it '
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
            self.log.info('motor_voltage resumed')

    def _publish_diagnostics(self) -> None:
        x = self.plant.x
        self.diagnostics.publish(
            'running' if self.started else 'waiting for the loop',
            {'clock_mode': self.ros_params['clock_mode'], 'step': self.k,
             'sim_time_s': self.t_ns * 1e-9, 'q1': x[0], 'q2': x[2],
             'applied_voltage': self.applied, 'late_samples': self.late_samples,
             'watchdog_events': self.watchdog_events, **self.latency.take(),
             'recorders': len(self.recorder_gate), 'recorder_holds': self.recorder_gate.holds,
             'recorders_dropped': self.recorder_gate.dropped, 'resets': self.resets.made,
             **self.rejects.as_values()})

    def destroy_node(self) -> None:
        feed = getattr(self, 'record_feed', None)  # None: refused before it was made
        if feed is not None:
            feed.close()  # the last batch, to the recorders
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    try:
        spin_node(PendubotSim, args)
    except SimTimeError as err:
        print(f'[{SIM_NODE}] error: {err}', file=sys.stderr, flush=True)
        sys.exit(2)


if __name__ == '__main__':
    main()
