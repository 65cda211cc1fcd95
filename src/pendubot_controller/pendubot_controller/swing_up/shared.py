"""What the swing-ups share: the feedback linearisation of link 1, its input-error
observer, the settle's brake, link 2's energy, the hanging test and the rest watch
(docs/design.md, docs/swing-up.md).

Partial feedback linearisation of link 1 (nominal model):

    tau = d11bar v + h1bar + phi1bar
    d11bar = d11 - d12^2 / d22,  h1bar = h1 - d12 h2 / d22,  phi1bar = phi1 - d12 phi2 / d22

with h = C(q, qdot) qdot and phi = g(q): link 1 then has the acceleration v [rad/s^2] and
link 2 swings freely. States x: (4,) [q1, q1dot, q2, q2dot] in rad, rad/s; voltages in V.
Plain floats per sample.

A gain that is a supervisor setting is declared there alone (settings.py): `from_setting`
makes a gain record's field of it (default from there) and `check_settings_fields` checks
the record's values against the settings' ranges.
"""

from __future__ import annotations

from dataclasses import field, fields
import math
from typing import Any

from pendubot_controller.settings import SETTING_SPECS, SupervisorSettings
from pendubot_model.model import NOMINAL, PendubotParams, dynamics_terms, wrap_angle

State = tuple[float, float, float, float]
_SPECS = {spec.name: spec for spec in SETTING_SPECS}


def from_setting(name: str) -> Any:
    """A gain record's field that is the supervisor setting ``name``: its default is the
    setting's, and `check_settings_fields` checks it against the setting's range."""
    return field(default=_SPECS[name].default, metadata={'setting': name})


def setting_range(name: str) -> tuple[float, float]:
    """(low, high): the range of the float supervisor setting ``name``."""
    bounds = _SPECS[name].float_range
    if bounds is None:
        raise ValueError(f'the setting {name} has no float range')
    return bounds


def check_settings_fields(record: Any) -> None:
    """ValueError naming the field and its setting if a field of the dataclass ``record``
    made by `from_setting` is outside that setting's range."""
    for f in fields(record):
        name = f.metadata.get('setting')
        if name is not None:
            try:
                _SPECS[name].check(getattr(record, f.name))
            except ValueError as err:
                raise ValueError(f'{type(record).__name__}.{f.name} (the setting {name}): '
                                 f'{err}') from None


def hanging_still(x: State) -> bool:
    """Both links hanging (within 0.1 rad) and nearly still (0.3 rad/s)."""
    return (abs(wrap_angle(x[0] + math.pi / 2)) < 0.1 and abs(wrap_angle(x[2])) < 0.1
            and abs(x[1]) < 0.3 and abs(x[3]) < 0.3)


def pfl_parts(x: State | list[float],
              params: PendubotParams = NOMINAL) -> tuple[float, float, float]:
    """(d11bar, h1bar, phi1bar) of the nominal model at x: (4,) [rad, rad/s]: the motor voltage for
    link-1 acceleration v is d11bar v + h1bar + phi1bar [V s^2/rad, V, V]."""
    d11, d12, d22, h1, h2, g1, g12 = dynamics_terms(x[0], x[1], x[2], x[3], params)
    phi1 = g1 + g12
    phi2 = g12
    r = d12 / d22
    return d11 - d12 * r, h1 - r * h2, phi1 - r * phi2


def pfl_terms(x: State | list[float],
              params: PendubotParams = NOMINAL) -> tuple[float, float]:
    """(d11bar, h1bar + phi1bar) at x: the motor voltage for link-1 acceleration v is
    d11bar v + (h1bar + phi1bar) [V s^2/rad, V]."""
    d11bar, h1bar, phi1bar = pfl_parts(x, params)
    return d11bar, h1bar + phi1bar


def pfl_torque(x: State | list[float], v: float,
               params: PendubotParams = NOMINAL) -> float:
    """Motor voltage [V] that gives link 1 the acceleration v [rad/s^2]."""
    gain, rest = pfl_terms(x, params)
    return gain * v + rest


def limited_pfl(x: State | list[float], v: float, params: PendubotParams,
                limit: float) -> tuple[float, float]:
    """(voltage [V], applied v [rad/s^2]): v clipped so that |voltage| <= limit."""
    gain, rest = pfl_terms(x, params)
    v = min(max(v, (-limit - rest) / gain), (limit - rest) / gain)
    return gain * v + rest, v


class LinkOneDisturbance:
    """Input-error observer on the feedback-linearised link 1 [rad/s^2].

    With q1'' = v + d (d: what the nominal model misses, e.g. a disturbance voltage,
    friction or wrong parameters, divided by d11bar), xi' = v + d_hat and
    d_hat = L (q1dot - xi) give d_hat' = L (d - d_hat): d_hat follows d with time
    constant 1/L [s]. `command` applies v - d_hat, so link 1 sees the v asked for.
    bandwidth: L [1/s], the setting swing_up_dob (its default and range).
    """

    def __init__(self, bandwidth: float = SupervisorSettings.swing_up_dob) -> None:
        _SPECS['swing_up_dob'].check(bandwidth)
        self.bandwidth = bandwidth
        self.xi: float | None = None
        self.d_hat = 0.0
        self.v_last = 0.0

    def advance(self, q1dot: float, dt: float) -> float:
        """Advance by dt [s] to the estimate q1dot [rad/s]; return d_hat [rad/s^2]."""
        if self.xi is None:
            self.xi = q1dot
        else:
            self.xi += (self.v_last + self.d_hat) * dt
        self.d_hat = self.bandwidth * (q1dot - self.xi)
        return self.d_hat

    def command(self, x: State | list[float], v: float, params: PendubotParams,
                limit: float) -> float:
        """Voltage [V] for link-1 acceleration v [rad/s^2] with d_hat removed, |V| <= limit."""
        voltage, self.v_last = limited_pfl(x, v - self.d_hat, params, limit)
        return voltage


def link2_energy(x: State | list[float], params: PendubotParams = NOMINAL) -> float:
    """Energy of link 2 as a pendulum about the elbow [V rad]: th2 (q1dot + q2dot)^2 / 2
    + th5 g0 sin(q1 + q2); th5 g0 upright and at rest, -th5 g0 hanging at rest."""
    w = x[1] + x[3]
    return 0.5 * params.th2 * w * w + params.th5 * params.g0 * math.sin(x[0] + x[2])


def settle_brake(x: State | list[float], kp: float, kd: float, dob: LinkOneDisturbance,
                 params: PendubotParams, extra: float = 0.0) -> float:
    """Settling [V]: the brake kp wrap(-pi/2 - q1) - kd q1dot [V/rad, V s/rad] on link 1
    (plus ``extra`` [V], e.g. an integral of the angle error) with the input error ``dob``
    observes removed (the caller advances it once a sample), so the arm comes to hang
    straight down, not where a constant torque would hold it. The brake only takes energy
    out of link 1's motion, whatever link 2 does, so a spinning arm stops."""
    gain, rest = pfl_terms(x, params)
    brake = kp * wrap_angle(-math.pi / 2 - x[0]) - kd * x[1]
    if extra:
        brake += extra
    return dob.command(x, (brake - rest) / gain, params, 0.9 * params.voltage_limit)


class RestWatch:
    """How long link 1 (q1) and link 2 (its own angle q1 + q2) have been still [s].

    Still: the angle, smoothed over ``smoothing`` [s] (first order), stayed within ``band``
    [rad] from its lowest to its highest since then. Judged from the angles alone: a torque
    the observer does not know of (e.g. the sim's hidden_torque) biases its velocity
    estimates at rest (by 0.5-1.2 rad/s at 1 V), and an encoder's limit cycle of a count
    or two is smoothed out, so neither counts as motion. Plain floats per sample.
    """

    def __init__(self, band: float, smoothing: float) -> None:
        self.band = band
        self.smoothing = smoothing
        #: per link [since, reference angle, lowest, highest, smoothed] [s, rad]
        self._links: list[list[float]] | None = None
        self._last_t = 0.0

    def reset(self) -> None:
        """Forget the past: both links are still since the next sample."""
        self._links = None

    def update(self, t: float, x: State) -> tuple[float, float]:
        """(link 1, link 2): how long each has been still at time t [s], x: (4,)."""
        angles = (x[0], x[0] + x[2])
        links = self._links
        if links is None:
            self._links = [[t, a, 0.0, 0.0, 0.0] for a in angles]
            self._last_t = t
            return 0.0, 0.0
        dt = t - self._last_t
        self._last_t = t
        k = dt / (self.smoothing + dt) if dt > 0.0 else 0.0
        still = []
        for link, a in zip(links, angles, strict=True):
            m = link[4] + k * (wrap_angle(a - link[1]) - link[4])
            low, high = min(link[2], m), max(link[3], m)
            if high - low > self.band:  # moved: still from now, the smoothing restarted here
                link[0], link[1], link[2], link[3], link[4] = t, a, 0.0, 0.0, 0.0
            else:
                link[2], link[3], link[4] = low, high, m
            still.append(t - link[0])
        return still[0], still[1]
