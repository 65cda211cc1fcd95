"""``NAME=VALUE`` settings of the rig (sim parameters) and of the controller for any run.

    --plant coulomb=0.15,0 --plant th_scale=1.1,0.9,1,1,1 --plant delay_samples=1
    --controller target_q1=1.9199 --controller gain_source=model

Plant names are the sim's rig parameters (pendubot_sim.effects.RIG_DEFAULTS) plus
``hidden_torque`` and ``voltage_limit``; controller names are the controller node's
parameters: the supervisor's settings, ``law.<name>`` for a parameter of a registered
balance law (``law.mu``, ``law.gamma``, ...) and ``mu``, the interface's other name of
``law.mu``. A law parameter reaches the run's law if it declares it (as on the rig, where
the node keeps every law's parameters). A value is read as its parameter's type:
comma-separated floats for arrays, ``true``/``false`` for booleans.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar, Protocol, TypeVar

from pendubot_controller.law_api import laws_parameters
from pendubot_controller.laws import MODES
from pendubot_controller.settings import LAW_ALIASES, LAW_PREFIX, law_params_of, settings_with
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_model.param_spec import ParamValue
from pendubot_sim.effects import RIG_DEFAULTS

#: Plant settings by name with their defaults (their types are the values' types).
PLANT_DEFAULTS: dict[str, object] = {**RIG_DEFAULTS, 'hidden_torque': 0.0,
                                     'voltage_limit': 10.0}


def law_defaults() -> dict[str, object]:
    """``law.<name>`` -> default of every registered balance law's parameters (the first
    law's that declares a name; a law that does not load is skipped), and each alias's."""
    defaults: dict[str, object] = {LAW_PREFIX + name: p.default
                                   for name, p in laws_parameters(MODES).items()}
    defaults.update({alias: defaults[name] for alias, name in LAW_ALIASES.items()
                     if name in defaults})
    return defaults


#: Controller settings by name with their defaults: the supervisor's settings and the
#: registered laws' parameters.
CONTROLLER_DEFAULTS: dict[str, object] = {
    **{f.name: f.default for f in fields(SupervisorSettings)}, **law_defaults()}

Settings = tuple[tuple[str, ParamValue], ...]


class Dataclass(Protocol):
    """Any dataclass instance (what `dataclasses.replace` takes)."""

    __dataclass_fields__: ClassVar[dict[str, Any]]


T = TypeVar('T', bound=Dataclass)


def parse_value(name: str, text: str, default: object) -> ParamValue:
    """``text`` as a value of ``default``'s type; ValueError with the reason if not."""
    text = text.strip()
    try:
        if isinstance(default, bool):
            if text.lower() not in ('true', 'false', '1', '0'):
                raise ValueError('expected true or false')
            return text.lower() in ('true', '1')
        if isinstance(default, tuple):
            values = tuple(float(v) for v in text.split(','))
            if len(values) != len(default):
                raise ValueError(f'expected {len(default)} comma-separated numbers')
            return values
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        return text
    except ValueError as err:
        raise ValueError(f'{name}={text!r}: {err}') from None


def parse_settings(items: Iterable[str] | None, defaults: dict[str, object],
                   what: str) -> Settings:
    """``NAME=VALUE`` strings -> ((name, value), ...) in order (a later one wins)."""
    out: dict[str, ParamValue] = {}
    for item in items or ():
        name, sep, text = item.partition('=')
        name = name.strip()
        if not sep:
            raise ValueError(f'{what} setting {item!r} is not NAME=VALUE')
        if name not in defaults:
            raise ValueError(f'unknown {what} setting {name!r}; known: {sorted(defaults)}')
        out[name] = parse_value(name, text, defaults[name])
    return tuple(out.items())


@dataclass(frozen=True)
class Overrides:
    """Plant and controller settings to apply to a run, as (name, value) pairs."""

    plant: Settings = ()
    controller: Settings = ()

    @classmethod
    def parse(cls, plant: Iterable[str] | None = None,
              controller: Iterable[str] | None = None) -> Overrides:
        """From ``--plant`` and ``--controller`` strings; checks that the result is a valid
        rig and supervisor (ValueError with the reason if not)."""
        ov = cls(parse_settings(plant, PLANT_DEFAULTS, 'plant'),
                 parse_settings(controller, CONTROLLER_DEFAULTS, 'controller'))
        ov.loop_config(LoopConfig()).true_rig()
        return ov

    def law_values(self) -> dict[str, ParamValue]:
        """The law parameters these settings give (``law.<name>``, without the prefix)."""
        names = ((LAW_ALIASES.get(name, name), value) for name, value in self.controller)
        return {name.removeprefix(LAW_PREFIX): value for name, value in names
                if name.startswith(LAW_PREFIX)}

    def settings(self, base: SupervisorSettings) -> SupervisorSettings:
        """``base`` with the controller settings; its law gets the law parameters it
        declares, ``base``'s and these (those of another law are left out, e.g. after a
        change of integrator_mode)."""
        if not self.controller:
            return base
        law: dict[str, ParamValue] = {}
        settings: dict[str, ParamValue] = {}
        for name, value in self.controller:
            name = LAW_ALIASES.get(name, name)
            if name.startswith(LAW_PREFIX):
                law[name.removeprefix(LAW_PREFIX)] = value
            else:
                settings[name] = value
        mode = str(settings.get('integrator_mode', base.integrator_mode))
        given = {**dict(base.law_params), **law}
        return settings_with({**settings, 'law_params': law_params_of(mode, given)}, base)

    def loop_config(self, config: LoopConfig) -> LoopConfig:
        """``config`` with the plant and controller settings."""
        plant = dict(self.plant)
        changes: dict[str, object] = {k: v for k, v in plant.items() if k in RIG_DEFAULTS}
        if 'hidden_torque' in plant:
            changes['hidden_torque'] = plant['hidden_torque']
        if 'voltage_limit' in plant:
            changes['plant'] = config.plant.with_changes(voltage_limit=plant['voltage_limit'])
        if self.controller:
            changes['supervisor'] = self.settings(config.supervisor)
        return config.with_changes(**changes)

    def on_case(self, case: T) -> T:
        """An experiment case (any dataclass with an ``overrides`` field) with these."""
        return replace(case, overrides=self)

NO_OVERRIDES = Overrides()
