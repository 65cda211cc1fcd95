"""pendubot_controller: the swing-up/balance supervisor as a ROS 2 node.

Answers every valid ``joint_states`` message with one ``motor_voltage`` command (the law's
output plus the disturbance; both taken and sent as serialized bytes, see
pendubot_msgs_py.wire) and, while anyone subscribes, one ``controller_state``
message (phase, mode, u_law, sigma/zeta; see pendubot_msgs_py.controller_state; sent as
serialized bytes too, and not built at all with no reader). The supervisor's
settings are ROS parameters of the same names, changeable while it runs; a refused value
changes nothing. A change that needs work (a balance law built or designed again, new
gains) is checked at once and made off the sample path, in force from a sample boundary
(live_change.py): the loop never waits for it. A law that then does not build for the new
values changes nothing: its parameters are set back, with an error in the log and on
``/diagnostics``.
It serves ``~/enable`` (``std_srvs/SetBool``, enable_gate.py): false, 0 V from the next
sample on in the phase ``idle`` (controller_state, /diagnostics) until true, which settles
the arm and swings it up again; it starts enabled.
When estimates stop for ``estimate_timeout`` the controller commands 0 V and, once they
return, recovers from hanging (settle, then a fresh swing-up). Malformed or absurd
estimates (beyond the plausibility bounds of node_tools) and stamps going backwards or far
ahead of the node's clock are dropped and counted; they never reach the supervisor.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from pendubot_controller.enable_gate import EnableGate
from pendubot_controller.gains import gains_for
from pendubot_controller.law_api import law_parameters, laws_parameters
from pendubot_controller.laws import MODES, ConditionalLaw
from pendubot_controller.live_change import (
    SWITCH_INTERVAL,
    WORK_SETTINGS,
    LiveChanges,
    differences,
)
from pendubot_controller.settings import (
    LAW_ALIASES,
    LAW_PREFIX,
    SETTING_NAMES,
    SETTING_SPECS,
    SupervisorSettings,
    settings_with,
)
from pendubot_controller.supervisor import Command, Supervisor
from pendubot_model.model import NOMINAL
from pendubot_model.param_spec import number, text
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, SAMPLE_RATE_RANGE_HZ, sample_period_ns
from pendubot_msgs_py.controller_state import state_values
from pendubot_msgs_py.diagnostics import Diagnostics, RejectCounter
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE_TOPIC,
    ENABLE_SERVICE,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
    VIEW_CONTROLLER_STATE_TOPIC,
)
from pendubot_msgs_py.node_params import ParameterBank, ParamSpec, ParamValue
from pendubot_msgs_py.node_tools import (
    StopFlag,
    check_not_ahead,
    loop_answer_publisher,
    spin_node,
)
from pendubot_msgs_py.qos import LOOP_QOS, RECORD_QOS
from pendubot_msgs_py.quick_log import QuickLog
from pendubot_msgs_py.record_feed import RecordFeed
from pendubot_msgs_py.stamp_guard import StampGuard, StampVerdict
from pendubot_msgs_py.validation import MAX_ANGLE, MAX_RATE, MessageError, check_within
from pendubot_msgs_py.view_feed import ViewFeed
from pendubot_msgs_py.wire import decode_joint_states, encode_controller_state, encode_voltage

#: The supervisor's settings as ROS parameters of the same names (declared once, in
#: pendubot_controller.settings).
SUPERVISOR_PARAMETERS = list(SETTING_SPECS)
#: The interface's other names of law parameters (settings.LAW_ALIASES: ``mu`` is
#: ``law.mu``), declared as their law declares them. Setting either name sets both, so both
#: always read back the same value.
ALIASES = LAW_ALIASES
_MU = next(p for p in ConditionalLaw.parameters if p.name == 'mu')
ALIAS_PARAMETERS = [replace(_MU, description=f'{_MU.description} (another name of law.mu: '
                            'setting either sets both)')]
_ALIAS_DEFAULTS = {spec.name: spec.default for spec in ALIAS_PARAMETERS}
PARAMETERS = SUPERVISOR_PARAMETERS + ALIAS_PARAMETERS + [
    # 0.2 s, not less: on a busy machine a node is sometimes held up for 50-70 ms, and a
    # hiccup taken for lost estimates drops a balanced arm. The amplifier's own watchdog
    # (the sim's command_timeout) has applied 0 V long before.
    ParamSpec('estimate_timeout', 0.2, 'no joint_states for this long [s, node clock]: '
              'command 0 V and recover when estimates return', float_range=(1e-3, 60.0)),
    ParamSpec('rate_hz', SAMPLE_RATE_HZ, 'the sample rate the balance law is built for (its '
              "dt = 1 / rate_hz); the sim's rate_hz (the starter sets both) [Hz]",
              float_range=SAMPLE_RATE_RANGE_HZ, read_only=True),
]


def law_parameter_specs(laws: Iterable[str]) -> list[ParamSpec]:
    """The ``law.<name>`` parameters of the laws ``laws`` (specs; a law that does not load
    is skipped). A name declared by several laws is one parameter, described and ranged
    by the first."""
    return [replace(p, name=LAW_PREFIX + name) for name, p in laws_parameters(laws).items()]


def joined(alias: str, values: Mapping[str, ParamValue]) -> ParamValue | None:
    """The one value of ``alias`` and its law parameter in ``values`` (None if neither is
    there): the one given, or the one that is not the default; ValueError if both are
    given, differ, and neither is the default."""
    a, b = values.get(alias), values.get(ALIASES[alias])
    if a is None or a == b:
        return b
    if b is None or b == _ALIAS_DEFAULTS[alias]:
        return a
    if a == _ALIAS_DEFAULTS[alias]:
        return b
    raise ValueError(f'{alias} is another name of {ALIASES[alias]}: they cannot be set to '
                     f'different values ({a!r}, {b!r})')


def settings_from(values: Mapping[str, ParamValue]) -> SupervisorSettings:
    """The supervisor settings that the node's parameter ``values`` give (ValueError as
    SupervisorSettings): every setting of the same name, the law's ``law.*`` values (an
    alias's, `joined`, for its law parameter)."""
    mode = (text(values, 'integrator_mode') if 'integrator_mode' in values
            else SupervisorSettings.integrator_mode)
    values = dict(values)
    for alias, name in ALIASES.items():
        value = joined(alias, values)
        if value is not None:
            values[name] = value
    names = [p.name for p in law_parameters(mode)]
    law_params = tuple((n, values[LAW_PREFIX + n]) for n in names if LAW_PREFIX + n in values)
    return settings_with({'law_params': law_params, **{
        k: v for k, v in values.items() if k in SETTING_NAMES and k != 'law_params'}})


def validate_settings(values: Mapping[str, ParamValue]) -> None:
    """Raise ValueError if the candidate parameter values are not a valid supervisor: a
    setting out of range, a law that does not load or construct, gains that do not exist."""
    rate_hz = number(values, 'rate_hz') if 'rate_hz' in values else SAMPLE_RATE_HZ
    Supervisor(settings_from(values), NOMINAL, sample_period=sample_period_ns(rate_hz) * 1e-9)


def check_settings(values: Mapping[str, ParamValue]) -> None:
    """`validate_settings` but for the work: a setting out of range, a law that does not
    load, a law parameter out of its range, gains that do not exist (a design from the
    model, cached, about 1 ms); not whether the law builds, which `LiveChanges` finds off
    the sample path."""
    settings = settings_from(values)
    gains_for(settings.gain_source, settings.target_q1, NOMINAL)


def parameter_values(settings: SupervisorSettings) -> dict[str, ParamValue]:
    """The node's parameters that give the ``WORK_SETTINGS`` of ``settings``: the law, its
    ``law.*`` parameters (and their aliases), the target and the gains."""
    values: dict[str, ParamValue] = {name: getattr(settings, name)
                                     for name in sorted(WORK_SETTINGS - {'law_params'})}
    law = settings.law_values()
    values.update({LAW_PREFIX + name: value for name, value in law.items()})
    values.update({alias: law[name[len(LAW_PREFIX):]] for alias, name in ALIASES.items()
                   if name[len(LAW_PREFIX):] in law})
    return values


class PendubotController(Node):
    """Swing-up, balance with the selected integrator mode, fall and loss recovery."""

    def __init__(self, **node_kw: Any) -> None:
        """node_kw: keyword arguments of rclpy's Node (e.g. context, parameter_overrides)."""
        super().__init__(CONTROLLER_NODE, **node_kw)
        self.stale = False
        self._last_receive_ns: int | None = None
        self.add_pre_set_parameters_callback(self._set_aliases_together)
        self._laws_declared = False  # until then the law's own parameters are not known
        self.ros_params = ParameterBank(self, PARAMETERS, self._validate, self._apply)
        self._declare_law_parameters()
        self._laws_declared = True
        values = self.ros_params.values
        self.supervisor = Supervisor(settings_from(values), NOMINAL,
                                     sample_period=sample_period_ns(
                                         self.ros_params.number('rate_hz')) * 1e-9)
        self.changes = LiveChanges(self.supervisor)
        self.gate = EnableGate(self.supervisor)
        self.stopping = StopFlag()
        self.create_service(SetBool, ENABLE_SERVICE, self._on_enable)
        self._join_aliases()
        self.rejects = RejectCounter(self)
        self.log = QuickLog(self.get_logger())  # the sample path's lines (quick_log)
        self.stamps = StampGuard()
        self.diagnostics = Diagnostics(self)
        self.voltage_pub = loop_answer_publisher(self, Float64, MOTOR_VOLTAGE_TOPIC)
        self.view_feed = ViewFeed(self, DiagnosticStatus, VIEW_CONTROLLER_STATE_TOPIC)
        self.record_feed = RecordFeed(self)  # motor_voltage, controller_state for recorders
        self.state_pub = self.create_publisher(DiagnosticStatus, CONTROLLER_STATE_TOPIC,
                                               RECORD_QOS)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_estimate, LOOP_QOS,
                                 raw=True)
        self.last_command: Command | None = None
        self._law_faults_logged = 0
        self.samples = 0
        self._last_check_ns: int | None = None
        self.create_timer(0.01, self._check_estimates)
        self.create_timer(1.0, self._publish_diagnostics)

    def _declare_law_parameters(self) -> None:
        """law.<p> for every registered law's parameters and the selected law's."""
        laws = [*MODES, self.ros_params.text('integrator_mode')]
        self.ros_params.declare_more(law_parameter_specs(laws))

    def _join_aliases(self) -> None:
        """At start-up, an alias and its law parameter take their `joined` value (``-p
        mu:=0.15`` and ``-p law.mu:=0.15`` alike; ValueError if both are given, differ)."""
        for alias, name in ALIASES.items():
            value = joined(alias, self.ros_params.values)
            if value is not None and (value, value) != (self.ros_params[alias],
                                                        self.ros_params.values.get(name)):
                self.set_parameters([Parameter(alias, value=value)])

    def _set_aliases_together(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set: setting an alias or its law parameter sets both to its value (a request
        that names both sets both to their `joined` value, or keeps both to be refused)."""
        named = {p.name: p for p in params}
        out = [p for p in params if p.name not in ALIASES and p.name not in ALIASES.values()]
        for alias, name in ALIASES.items():
            given = {n: named[n].value for n in (alias, name) if n in named}
            if not given:
                continue
            try:
                value = joined(alias, given)
            except ValueError:
                out += [named[alias], named[name]]
                continue
            first = [n for n in (alias, name) if n in named]  # a refusal names these first
            out += [Parameter(n, value=value)
                    for n in first + [n for n in (alias, name) if n not in first]]
        return out

    def loop_running(self) -> bool:
        """Estimates are coming in: a change must not hold the loop up."""
        return self._last_receive_ns is not None and not self.stale

    def _validate(self, values: Mapping[str, ParamValue]) -> None:
        """The on-set check: in full while the loop is not running, else all but whether
        the law builds (`check_settings`; `LiveChanges` finds that off the sample path). At
        start-up, before the law's own parameters are declared (a law may need one, as
        ``policy`` its ``law.policy_file``), nothing: the supervisor built next checks
        the whole set, with them."""
        if self._laws_declared:
            (check_settings if self.loop_running() else validate_settings)(values)

    def _apply(self, changes: Mapping[str, ParamValue]) -> None:
        if 'integrator_mode' in changes:
            try:
                self._declare_law_parameters()
            except Exception as err:  # noqa: BLE001 - e.g. a start-up override it refuses
                self.get_logger().error(f'parameters of law {changes["integrator_mode"]!r}: '
                                        f'{err}; it runs with its defaults')
        if not any(k in SETTING_NAMES or k.startswith(LAW_PREFIX) for k in changes):
            return
        new = settings_from(self.ros_params.values)
        settings = differences(new, self.changes.wanted)
        if settings:
            self.changes.request(new, running=self.loop_running())
            when = 'from a sample boundary, once made' if self.changes.pending else 'now'
            self.changes.off_loop(self.get_logger().info, f'settings changed ({when}): {settings}')

    def _change_failed(self, reason: str) -> None:
        """A change prepared off the loop did not build: nothing changed; its parameters
        are set back to the settings in force."""
        self.get_logger().error('a settings change was not made (the law or swing-up did '
                                f'not build): {reason}; its parameters are set back')
        back = parameter_values(self.supervisor.settings)
        back = {k: v for k, v in back.items()
                if k in self.ros_params.values and self.ros_params[k] != v}
        if back:
            self.set_parameters([Parameter(k, value=v) for k, v in back.items()])

    def _on_estimate(self, data: bytes) -> None:
        """data: a serialized ``joint_states`` message."""
        try:
            stamp_ns, x = decode_joint_states(data)
            # the bounds written out; check_within says what was refused
            if not (abs(x[0]) <= MAX_ANGLE and abs(x[2]) <= MAX_ANGLE):
                check_within(x[0::2], MAX_ANGLE, 'joint_states position')
            if not (abs(x[1]) <= MAX_RATE and abs(x[3]) <= MAX_RATE):
                check_within(x[1::2], MAX_RATE, 'joint_states velocity')
            received_ns = check_not_ahead(self, stamp_ns, JOINT_STATES_TOPIC)
            if self.stamps.check(stamp_ns, JOINT_STATES_TOPIC) is StampVerdict.RESTART:
                self.log.warning('estimate clock restarted: recovering from hanging')
                self.supervisor.notify_estimates_lost()
            failed = self.changes.at_sample() if self.changes.pending else None
            cmd = self.gate.update(stamp_ns * 1e-9, x)
        except (MessageError, ValueError) as err:
            self.rejects.reject(JOINT_STATES_TOPIC, str(err))
            return
        volts, recorded = encode_voltage(cmd.voltage), self.record_feed.active()
        self.voltage_pub.publish(volts)  # first: the loop waits for it
        self.record_feed.published(MOTOR_VOLTAGE_TOPIC, volts, stamp_ns, recorded)
        if failed is not None:
            self._change_failed(failed)
        self._last_receive_ns = received_ns
        self.stale = False
        self.samples += 1
        self.last_command = cmd
        listened = recorded or self.state_pub.get_subscription_count() > 0
        viewed = self.view_feed.due()
        if listened or viewed:  # nobody listening: not built
            try:
                state = encode_controller_state(stamp_ns, cmd.phase, cmd.mode, cmd.u_law,
                                                cmd.voltage, cmd.disturbance,
                                                state_values(cmd.state))
            except (TypeError, ValueError) as err:  # a law's state() that is no number
                self.rejects.reject(CONTROLLER_STATE_TOPIC, f'law state: {err}')
                return
            if listened:
                self.state_pub.publish(state)
                self.record_feed.published(CONTROLLER_STATE_TOPIC, state, stamp_ns, recorded)
            if viewed:
                self.view_feed.publish(state)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        """The enable service: false, 0 V from the next sample (idle); true, settle and
        swing up again (enable_gate.py)."""
        response.success, response.message = self.gate.request(request.data, self.stopping())
        self.get_logger().info(f'enable {str(request.data).lower()}: {response.message}')
        return response

    def _check_estimates(self) -> None:
        """Stop driving when estimates stop; recover from hanging when they return."""
        now = self.get_clock().now().nanoseconds
        timeout = self.ros_params.number('estimate_timeout')
        # A check running late means this process was held up: estimates that came
        # meanwhile may still be queued behind this check. Judge at the next check.
        held_up = self._last_check_ns is not None and (now - self._last_check_ns) * 1e-9 > timeout
        self._last_check_ns = now
        if self._last_receive_ns is None or self.stale or held_up:
            return
        age = (now - self._last_receive_ns) * 1e-9
        if age > timeout:
            self.stale = True
            self.supervisor.notify_estimates_lost()
            volts = encode_voltage(0.0)
            self.voltage_pub.publish(volts)
            self.record_feed.published(MOTOR_VOLTAGE_TOPIC, volts, -1,  # of no sample
                                       self.record_feed.active())
            self.log.warning(
                f'no joint_states for {age:.3f} s: commanding 0 V; will settle and swing '
                'up again when estimates return')

    def destroy_node(self) -> None:
        self.changes.close()
        self.record_feed.close()  # the last batch, to the recorders
        super().destroy_node()

    def _publish_diagnostics(self) -> None:
        cmd = self.last_command
        sup = self.supervisor
        if sup.law_faults > self._law_faults_logged:
            self.get_logger().error(
                f'the balance law failed {sup.law_faults - self._law_faults_logged} time(s) '
                f'(0 V, then recovery from hanging); last: {sup.last_law_fault}')
            self._law_faults_logged = sup.law_faults
        self.diagnostics.publish(
            cmd.phase if cmd else 'waiting for joint_states',
            {'mode': sup.settings.integrator_mode, 'enabled': self.gate.enabled,
             'samples': self.samples,
             'catches': sup.catches, 'falls': sup.falls, 'law_faults': sup.law_faults,
             'last_law_fault': sup.last_law_fault, 'estimates_stale': self.stale,
             'swing_ups_missed_in_a_row': sup.watch.misses, 'timeouts': sup.timeouts,
             'changes_made_off_the_loop': self.changes.committed,
             'changes_not_made': self.changes.failed,
             **self.rejects.as_values()},
            errors={'estimates stale': self.stale}, warnings={sup.warning: bool(sup.warning)})


def main(args: list[str] | None = None) -> None:
    # A change made off the loop holds the GIL while it works: the loop's thread gets it
    # back within this, not Python's 5 ms (live_change.py).
    sys.setswitchinterval(SWITCH_INTERVAL)
    spin_node(PendubotController, args)


if __name__ == '__main__':
    main()
