"""Effects of a real rig between the controller's command and the arm, all off by default.

Path of one sample's command ``V_k`` [V] (sample period dt):

1. delay: ``delay_samples`` N whole samples (computation/transport); the amplifier gets
   ``V_{k-N}`` over [t_k, t_k+1] (0 V before the first N commands);
2. D/A converter: ``dac_bits`` b bits over +-voltage_limit, LSB = 2 voltage_limit / 2^b,
   codes -2^(b-1) .. 2^(b-1) - 1 (0 bits: exact);
3. amplifier saturation at +-voltage_limit. Steps 1-3 give the voltage the D/A card
   wrote, which the sim reports as applied (``encoders`` effort[0]);
4. amplifier bandwidth: a first-order lag with time constant ``amplifier_time_constant``
   T [s] (0: none), solved exactly for the held input; each RK4 sub-step gets its mean
   output over the sub-step;
5. torque added at the motor, unknown to observer and controller: the constant
   ``hidden_torque``, seeded white noise (``torque_noise``, standard deviation [V], one
   draw per sample, held over it) and seeded rectangular pulses (``pulse_amplitude`` [V],
   random sign, ``pulse_width`` [s], starts spaced uniformly in [0.5, 1.5] times
   ``pulse_interval`` [s]). Noise and pulses draw from their own ``random.Random`` seeded
   from ``effects_seed``, so a run repeats exactly.

Plain Python floats and the random module only: the same numbers on every machine.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import Field, dataclass, fields, make_dataclass
import math
import random
from typing import TYPE_CHECKING, Any, ClassVar

from pendubot_model.model import PendubotParams
from pendubot_model.param_spec import ParamSpec, ParamValue, floats, integer, number

#: Every rig setting, declared once (default: the thesis model, i.e. off; range; meaning):
#: the sim's parameters, `PlantEffects`' fields and the in-process loop's (LoopConfig).
#: Friction and model mismatch: viscous (2,) [V s/rad], coulomb (2,) [V], static_friction
#: (2,) [V] per joint (shoulder, elbow); th_scale (5,): true th_i = nominal th_i * scale_i.
RIG_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('viscous', (0.0, 0.0), 'viscous friction per joint (shoulder, '
              'elbow) [V s/rad]', float_range=(0.0, 10.0), read_only=True),
    ParamSpec('coulomb', (0.0, 0.0), 'Coulomb friction per joint [V]',
              float_range=(0.0, 10.0), read_only=True),
    ParamSpec('static_friction', (0.0, 0.0), 'break-away (stiction) '
              'torque per joint [V]; a still joint holds while it needs at most '
              'max(static, coulomb)', float_range=(0.0, 10.0), read_only=True),
    ParamSpec('th_scale', (1.0, 1.0, 1.0, 1.0, 1.0), 'true th1..th5 = nominal times these '
              '(observer and controller keep the nominal model)', float_range=(0.1, 10.0),
              read_only=True),
    ParamSpec('amplifier_time_constant', 0.0,
              'amplifier bandwidth as a first-order lag [s] (0: none)',
              float_range=(0.0, 1.0), read_only=True),
    ParamSpec('delay_samples', 0, 'command delay in whole '
              'samples (computation/transport)', int_range=(0, 1000), read_only=True),
    ParamSpec('dac_bits', 0, 'D/A resolution in bits over '
              '+/- voltage_limit (0: exact)', int_range=(0, 32), read_only=True),
    ParamSpec('torque_noise', 0.0, 'standard deviation of white '
              'torque noise at the motor, one draw per sample [V]', float_range=(0.0, 10.0),
              read_only=True),
    ParamSpec('pulse_amplitude', 0.0, 'amplitude of random-sign '
              'torque pulses at the motor [V] (0: none)', float_range=(0.0, 20.0),
              read_only=True),
    ParamSpec('pulse_width', 0.05, 'duration of each pulse [s]',
              float_range=(1e-4, 10.0), read_only=True),
    ParamSpec('pulse_interval', 2.0, 'mean time between pulse '
              'starts [s] (uniform in 0.5-1.5 times this)', float_range=(1e-3, 1e4),
              read_only=True),
    ParamSpec('effects_seed', 0, 'seed of the torque noise and '
              'pulses', int_range=(0, 2**62), read_only=True),
)
RIG_SPEC_BY_NAME = {spec.name: spec for spec in RIG_SPECS}
#: Every rig setting by name with its default (the thesis model).
RIG_DEFAULTS: dict[str, ParamValue] = {spec.name: spec.default for spec in RIG_SPECS}
#: Every rig setting as one frozen value (``RigSettings(delay_samples=2)``): a field per
#: `RIG_SPECS` entry, named and defaulted as there (the in-process loop's
#: ``LoopConfig.rig``). Checked by `build_rig`, with the sim's ranges.
if TYPE_CHECKING:
    class RigSettings:
        """What a type checker knows of the class made below from `RIG_SPECS`: a frozen
        dataclass whose fields, set by keyword, are rig settings' values."""

        __dataclass_fields__: ClassVar[dict[str, Field[Any]]]

        def __init__(self, **settings: ParamValue) -> None:
            ...

        def __getattr__(self, name: str) -> ParamValue:
            ...
else:
    RigSettings = make_dataclass(
        'RigSettings', [(spec.name, type(spec.default), spec.default) for spec in RIG_SPECS],
        frozen=True, namespace={'__doc__': "Rig settings by name, as the sim's parameters "
                                           '(RIG_SPECS).', '__module__': __name__})

#: The friction and model-mismatch settings (the arm's, not the motor path's).
FRICTION_DEFAULTS: dict[str, tuple[float, ...]] = {
    name: floats(RIG_DEFAULTS, name)
    for name in ('viscous', 'coulomb', 'static_friction', 'th_scale')}


@dataclass(frozen=True)
class PlantEffects:
    """Rig effects beyond the rigid-body model; the defaults are the thesis model (each
    field declared, with its range, in `RIG_SPECS`)."""

    amplifier_time_constant: float = number(RIG_DEFAULTS, 'amplifier_time_constant')
    delay_samples: int = integer(RIG_DEFAULTS, 'delay_samples')
    dac_bits: int = integer(RIG_DEFAULTS, 'dac_bits')
    torque_noise: float = number(RIG_DEFAULTS, 'torque_noise')
    pulse_amplitude: float = number(RIG_DEFAULTS, 'pulse_amplitude')
    pulse_width: float = number(RIG_DEFAULTS, 'pulse_width')
    pulse_interval: float = number(RIG_DEFAULTS, 'pulse_interval')
    effects_seed: int = integer(RIG_DEFAULTS, 'effects_seed')

    def __post_init__(self) -> None:
        for f in fields(self):
            RIG_SPEC_BY_NAME[f.name].check(getattr(self, f.name))

    @property
    def active(self) -> bool:
        """True if any effect is on."""
        return self != NO_EFFECTS


NO_EFFECTS = PlantEffects()


def build_rig(base: PendubotParams, settings: Mapping[str, object]
              ) -> tuple[PendubotParams, PlantEffects]:
    """The true arm and its effects from rig settings (names of RIG_DEFAULTS; missing
    ones default). Friction adds to base's, th_scale multiplies base's th_i; raises
    ValueError on a bad value or an unknown name."""
    unknown = set(settings) - set(RIG_DEFAULTS)
    if unknown:
        raise ValueError(f'unknown rig setting(s) {sorted(unknown)}; '
                         f'known: {sorted(RIG_DEFAULTS)}')
    s: dict[str, Any] = {**RIG_DEFAULTS, **settings}  # each value checked where it is used
    for name, default in FRICTION_DEFAULTS.items():
        value = tuple(s[name])
        if len(value) != len(default):
            raise ValueError(f'{name} needs {len(default)} values, got {value!r}')
    params = base
    if tuple(s['th_scale']) != FRICTION_DEFAULTS['th_scale']:
        params = params.scaled(tuple(s['th_scale']))
    friction = {name: tuple(float(a) + float(b)
                            for a, b in zip(getattr(base, name), s[key], strict=True))
                for name, key in (('viscous', 'viscous'), ('coulomb', 'coulomb'),
                                  ('static', 'static_friction'))}
    if any(friction[n] != getattr(base, n) for n in friction):
        params = params.with_changes(**friction)
    effects = PlantEffects(**{f.name: s[f.name] for f in fields(PlantEffects)})
    return params, effects


def dac_output(voltage: float, bits: int, limit: float) -> float:
    """D/A output [V] for ``voltage`` [V]: nearest code of a ``bits``-bit converter over
    +-limit (clamped to its codes); ``bits = 0`` returns the voltage unchanged."""
    if bits == 0:
        return voltage
    lsb = 2.0 * limit / (1 << bits)
    half = 1 << (bits - 1)
    code = min(max(round(voltage / lsb), -half), half - 1)
    return code * lsb


class DelayLine:
    """A pure delay of n whole samples; the first n outputs are ``initial``."""

    def __init__(self, n: int, initial: float = 0.0) -> None:
        self.n = n
        self._queue: deque[float] = deque([initial] * n)

    def push(self, value: float) -> float:
        """Put this sample's value in; return the value of n samples ago."""
        if self.n == 0:
            return value
        self._queue.append(value)
        return self._queue.popleft()


class FirstOrderLag:
    """T y' = u - y, exact for u held: y(t + h) = u + (y - u) exp(-h / T)."""

    def __init__(self, time_constant: float, y0: float = 0.0) -> None:
        self.time_constant = time_constant
        self.y = y0

    def advance(self, u: float, h: float) -> float:
        """Hold u over h [s]; return the mean output over the interval (y updated)."""
        if self.time_constant == 0.0:
            self.y = u
            return u
        a = math.exp(-h / self.time_constant)
        mean = u + (self.y - u) * self.time_constant / h * (1.0 - a)
        self.y = u + (self.y - u) * a
        return mean


class TorqueDisturbances:
    """Seeded torque noise and pulses at the motor [V], one value per sample."""

    def __init__(self, effects: PlantEffects) -> None:
        self.effects = effects
        self._noise = random.Random(2 * effects.effects_seed + 1)
        self._pulses = random.Random(2 * effects.effects_seed + 2)
        self._pulse_start = self._draw_gap()
        self._pulse_sign = self._draw_sign()

    def _draw_gap(self) -> float:
        return self.effects.pulse_interval * (0.5 + self._pulses.random())

    def _draw_sign(self) -> float:
        return 1.0 if self._pulses.random() < 0.5 else -1.0

    def pulse(self, t: float) -> float:
        """Pulse torque [V] for the sample starting at t [s] (t non-decreasing)."""
        e = self.effects
        if e.pulse_amplitude == 0.0:
            return 0.0
        while t >= self._pulse_start + e.pulse_width:
            self._pulse_start += self._draw_gap()
            self._pulse_sign = self._draw_sign()
        return self._pulse_sign * e.pulse_amplitude if t >= self._pulse_start else 0.0

    def noise(self) -> float:
        """This sample's noise torque [V] (a draw of N(0, torque_noise^2))."""
        sigma = self.effects.torque_noise
        return self._noise.gauss(0.0, sigma) if sigma > 0.0 else 0.0
