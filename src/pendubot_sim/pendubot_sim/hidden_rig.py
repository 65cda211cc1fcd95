"""A rig's hidden settings, handed to the sim outside its parameters (ROS-free).

The lab course (``lab rig``) runs a student on a rig whose true th_i, friction, amplifier
lag and encoder zeros the student must find. They reach the sim in the environment
variable `HIDDEN_RIG_ENV` (JSON: rig settings by their `effects.RIG_SPECS` names, and
``encoder_zero_offset`` (2,) [rad]), which the sim reads once at start-up and applies on
top of its parameters, which keep their (nominal) values: the hidden values appear in no
parameter, topic or log. This is not a security boundary (the process's environment is
readable by its user, the code is open): it withholds what a real rig's datasheet does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import json
from typing import Any

from pendubot_model.param_spec import ParamValue
from pendubot_sim.effects import RIG_DEFAULTS

#: The environment variable the sim reads its hidden settings from.
HIDDEN_RIG_ENV = 'PENDUBOT_HIDDEN_RIG'
ZERO_KEY = 'encoder_zero_offset'


@dataclass(frozen=True)
class HiddenRig:
    """rig: rig settings by name (over the parameters'); encoder_zero: (2,) [rad] added to
    the parameters' encoder zero offsets."""

    rig: dict[str, ParamValue]
    encoder_zero: tuple[float, float] = (0.0, 0.0)


def encode(rig: Mapping[str, Any], encoder_zero: tuple[float, float]) -> str:
    """The value of `HIDDEN_RIG_ENV` for these settings."""
    return json.dumps({**{k: list(v) if isinstance(v, tuple) else v for k, v in rig.items()},
                       ZERO_KEY: list(encoder_zero)})


def from_environment(environ: Mapping[str, str]) -> HiddenRig:
    """The hidden settings in ``environ`` (none if `HIDDEN_RIG_ENV` is unset); ValueError
    naming what is wrong (the values themselves are not repeated)."""
    text = environ.get(HIDDEN_RIG_ENV, '')
    if not text:
        return HiddenRig({})
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f'{HIDDEN_RIG_ENV} is not JSON ({err.msg})') from None
    if not isinstance(data, dict):
        raise ValueError(f'{HIDDEN_RIG_ENV} must be a JSON object')
    unknown = sorted(set(data) - set(RIG_DEFAULTS) - {ZERO_KEY})
    if unknown:
        raise ValueError(f'{HIDDEN_RIG_ENV} names unknown settings {unknown}')
    zero = data.pop(ZERO_KEY, (0.0, 0.0))
    if not (isinstance(zero, list | tuple) and len(zero) == 2
            and all(isinstance(z, int | float) for z in zero)):
        raise ValueError(f'{HIDDEN_RIG_ENV}: {ZERO_KEY} must be two numbers')
    rig = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return HiddenRig(rig, (float(zero[0]), float(zero[1])))
