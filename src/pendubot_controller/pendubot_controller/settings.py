"""The supervisor's settings, each declared once: default, range or choices, description.

`SupervisorSettings` is the in-process form (a frozen dataclass, validated on creation);
`SETTING_SPECS` are the same declarations as `ParamSpec`s, from which the controller node
makes its ROS parameters and the tools check their options. The balance law's own
parameters (docs/controllers.md), the conditional law's mu and gamma among them, are
declared by the law and travel in ``law_params``; the controller node makes each the ROS
parameter ``law.<name>``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
import math
from typing import Any

from pendubot_controller.gains import GAIN_SOURCES
from pendubot_controller.law_api import law_factory, law_parameters, law_values
from pendubot_model.model import THESIS_TARGET_Q1
from pendubot_model.param_spec import ParamSpec, ParamValue

#: The lab's swing-ups (registered names; swing_up_method takes any swing-up spec, see
#: swing_up_api.py): pfl, the thesis's PD swing-up (default, catch at 0.60 s on the ideal
#: rig); energy, the swing-up for a rig that is not ideal (docs/swing-up.md).
SWING_UP_METHODS = ('pfl', 'energy')
#: A balance law's own parameter p is the controller node's ROS parameter law.p.
LAW_PREFIX = 'law.'
#: Other names of law parameters that the interface fixes (docs/interface.md): the
#: controller's ROS parameter ``mu`` (and the starter's ``--mu``) is ``law.mu``, the
#: conditional law's boundary layer. Setting either sets both.
LAW_ALIASES = {'mu': LAW_PREFIX + 'mu'}


def setting(default: ParamValue, description: str, **bounds: Any) -> Any:
    """A settings field: its default and its ParamSpec's description, float_range,
    int_range or choices."""
    return field(default=default, metadata={'spec': dict(description=description, **bounds)})


@dataclass(frozen=True)
class SupervisorSettings:
    """Run-time settings of the supervisor (angles rad, voltages V, times s); what each
    means is its description in `SETTING_SPECS` (and docs/interface.md).

    The energy swing-up (swing_up_method 'energy', docs/swing-up.md) uses every
    ``swing_up_*``, ``catch_rate*``, ``capture_time`` and ``retry_energy_step``; the pfl
    swing-up only swing_up_kp, swing_up_kd and catch_window. law_params: ((name, value),
    ...) for parameters the balance law declares (the others keep their defaults), e.g.
    (('mu', 0.15),) for the conditional law; `law_params_of` picks them from a mapping.
    """

    integrator_mode: str = setting(
        'conditional', 'balance law: a registered name (the lab has none, integral and '
        'conditional), package.module:attr or path/file.py:attr (docs/controllers.md)')
    disturbance_voltage: float = setting(
        0.0, 'constant disturbance d added to the balance law output, V = u_law + d [V] '
        '(thesis experiment: -1.6)', float_range=(-10.0, 10.0))
    disturbance_in_swing_up: bool = setting(
        False, 'also add the disturbance during swing-up and settling')
    target_q1: float = setting(
        THESIS_TARGET_Q1, 'balance target: link 1 angle [rad]; link 2 is upright '
        '(q2 = pi/2 - q1)', float_range=(-math.pi, math.pi))
    gain_source: str = setting(
        'thesis', 'balance gains: the thesis Appendix A values (75 deg only) or designed '
        'from the model for the target', choices=GAIN_SOURCES)
    swing_up_kp: float = setting(60.0, 'swing-up link-1 stiffness kp [1/s^2]',
                                 float_range=(1e-3, 1e4))
    swing_up_kd: float = setting(9.0, 'swing-up link-1 damping kd [1/s]',
                                 float_range=(1e-3, 1e3))
    catch_window: float = setting(
        0.3, 'switch to balance when |q1 - q1_ref| and |q1 + q2 - pi/2| are both below '
        'this [rad]', float_range=(1e-3, math.pi))
    fall_angle: float = setting(
        0.8, 'a fall: link 2 further than this from upright while balancing [rad]',
        float_range=(1e-3, math.pi))
    settle_kp: float = setting(0.2, 'settling PD on link 1 (hanging) [V/rad]',
                               float_range=(1e-3, 1e3))
    settle_kd: float = setting(0.2, 'settling PD on link 1 [V s/rad]', float_range=(1e-3, 1e3))
    settle_time: float = setting(
        1.0, 'the arm must be still and hanging this long before a new swing-up [s]',
        float_range=(1e-3, 600.0))
    swing_up_method: str = setting(
        'pfl', 'swing-up: pfl (the thesis PD swing-up), energy (energy pumping with an '
        'input-error observer, for a rig that is not ideal), another registered name, '
        'package.module:Class or path/file.py:Class (docs/swing-up.md)')
    swing_up_ke: float = setting(400.0, 'energy swing-up: pumping gain [1/(V rad s^2)]',
                                 float_range=(1e-3, 1e5))
    swing_up_a_max: float = setting(
        150.0, 'energy swing-up: largest pumping acceleration of link 1 [rad/s^2]',
        float_range=(1e-3, 1e4))
    swing_up_timeout: float = setting(
        3.0, 'a swing-up not caught within this long settles and tries again [s]',
        float_range=(1e-3, 600.0))
    catch_rate: float = setting(
        1.2, "energy swing-up: catch only with link 2's unstable mode (q1dot + q2dot) + "
        'sqrt(th5 g0 / th2) tilt below this, a third of it on the adverse side [rad/s]',
        float_range=(1e-3, 100.0))
    catch_rate_link1: float = setting(
        1.5, 'energy swing-up: catch only with |q1dot| below this [rad/s]',
        float_range=(1e-3, 100.0))
    capture_time: float = setting(
        1.5, 'energy swing-up: the capture law holds the arm this long before the balance '
        'law takes over [s]', float_range=(0.0, 60.0))
    swing_up_coast: float = setting(
        0.6, 'energy swing-up: no pumping within this angle of upright [rad]',
        float_range=(1e-3, math.pi))
    swing_up_energy: float = setting(
        1.0, 'energy swing-up: target link-2 energy as a multiple of its upright energy '
        'th5 g0', float_range=(0.1, 3.0))
    swing_up_dob: float = setting(
        50.0, 'energy swing-up: bandwidth of the link-1 input-error observer [1/s]',
        float_range=(1e-3, 1e3))
    retry_energy_step: float = setting(
        0.05, 'energy swing-up: change of the energy target per retry (+, -, +2x, -2x, '
        '...)', float_range=(0.0, 1.0))
    swing_up_estimate: bool = setting(
        True, "energy swing-up: estimate link 2's th5 g0 / th2 and th3 / th2 from its "
        'swings and pump and capture with them')
    swing_up_apex_gain: float = setting(
        0.5, 'energy swing-up: gain of the energy-target correction from link 2 turning '
        'back short of upright or passing over it (0: off)', float_range=(0.0, 10.0))
    law_params: tuple[tuple[str, ParamValue], ...] = ()

    def __post_init__(self) -> None:
        for spec in SETTING_SPECS:
            spec.check(getattr(self, spec.name))
        law_factory(self.integrator_mode)  # LawSpecError (a ValueError) with the reason
        # imported here: the swing-ups' shared parts read these settings' declarations
        from pendubot_controller.swing_up_api import swing_up_class
        swing_up_class(self.swing_up_method)  # LawSpecError with the reason
        self.law_values()

    def law_values(self) -> dict[str, ParamValue]:
        """Every parameter of the balance law with its value (ValueError: a value out of
        its declared range or a name it does not declare)."""
        given = dict(self.law_params)
        if len(given) != len(self.law_params):
            raise ValueError(f'law_params names a parameter twice: {self.law_params!r}')
        return law_values(self.integrator_mode, given)


def law_params_of(spec: str, values: Mapping[str, ParamValue]
                  ) -> tuple[tuple[str, ParamValue], ...]:
    """`SupervisorSettings.law_params` for the balance law ``spec`` from ``values``: the
    values of the parameters it declares, in its order; any other is left out (e.g. the
    thesis cases' mu for the integral law). LawSpecError if the law does not load."""
    return tuple((p.name, values[p.name]) for p in law_parameters(spec) if p.name in values)


def settings_with(values: Mapping[str, object], base: SupervisorSettings | None = None
                  ) -> SupervisorSettings:
    """The settings ``values`` names (law_params among them) and ``base``'s, or the
    defaults, for the others. A value of any type is taken: the settings check each on
    creation against its declaration (ValueError if it is of another type or out of range;
    TypeError for a name that is no setting)."""
    given: dict[str, Any] = dict(values)
    return SupervisorSettings(**given) if base is None else replace(base, **given)


def _spec_of(f: Any) -> ParamSpec:
    return ParamSpec(f.name, f.default, **f.metadata['spec'])


#: Every supervisor setting but law_params as a ParamSpec, in field order.
SETTING_SPECS: tuple[ParamSpec, ...] = tuple(
    _spec_of(f) for f in fields(SupervisorSettings) if 'spec' in f.metadata)
SETTING_NAMES = frozenset(f.name for f in fields(SupervisorSettings))
