"""Finding balance laws, swing-ups and controllers by name: one registry, free of ROS.

A spec names an object in one of three ways:

- a name registered in an entry-point group: ``conditional``, ``my_lqr`` (a package
  registers it in its ``setup.py``: ``entry_points={'pendubot_controller.laws':
  ['my_lqr = my_pkg.lqr:LqrLaw']}``; the lab's own laws are registered the same way);
- ``package.module:attr``, an importable module and an attribute of it;
- ``path/to/file.py:attr``, a Python file and an attribute defined in it.

`load_object` resolves a spec or raises `LawSpecError` with the reason (the name that
is unknown and the names that are known, or the import error), never anything else.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
from pathlib import Path
import sys
from types import ModuleType

#: The entry-point group of balance laws (docs/controllers.md).
LAW_GROUP = 'pendubot_controller.laws'
#: The entry-point group of whole controllers that replace the supervisor in-process.
CONTROLLER_GROUP = 'pendubot_controller.controllers'
#: The entry-point group of swing-ups (docs/swing-up.md#your-own-swing-up).
SWING_UP_GROUP = 'pendubot_controller.swing_ups'


class LawSpecError(ValueError):
    """A spec that names nothing loadable; the message says why."""


def registered(group: str = LAW_GROUP) -> dict[str, importlib.metadata.EntryPoint]:
    """The entry points of ``group`` by name (first one wins on a duplicate name)."""
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for entry in importlib.metadata.entry_points(group=group):
        found.setdefault(entry.name, entry)
    return found


def registered_names(group: str = LAW_GROUP) -> tuple[str, ...]:
    """The names registered in ``group``, sorted."""
    return tuple(sorted(registered(group)))


def is_spec_form(spec: str) -> bool:
    """True if ``spec`` is a ``module:attr`` or ``file.py:attr`` spec, not a bare name."""
    return ':' in spec


def _load_file(path: Path) -> ModuleType:
    """Import the Python file ``path`` as a module of its own (cached by resolved path)."""
    path = path.expanduser().resolve()
    name = f'pendubot_user_file_{abs(hash(str(path))):x}'
    cached = sys.modules.get(name)
    if cached is not None:
        return cached
    if not path.is_file():
        raise LawSpecError(f'no such file {str(path)!r}')
    module_spec = importlib.util.spec_from_file_location(name, path)
    if module_spec is None or module_spec.loader is None:
        raise LawSpecError(f'cannot import {str(path)!r} as Python')
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def load_object(spec: str, group: str = LAW_GROUP) -> object:
    """The object that ``spec`` names (see the module docstring).

    Raises LawSpecError with the reason: an unknown name (listing the registered ones), a
    module or file that does not import (with its error), a missing attribute.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise LawSpecError(f'a law or controller spec must be a non-empty string, got {spec!r}')
    spec = spec.strip()
    try:
        if not is_spec_form(spec):
            entry = registered(group).get(spec)
            if entry is None:
                known = ', '.join(registered_names(group)) or 'none'
                raise LawSpecError(f'unknown name {spec!r} in {group} (registered: {known}; '
                                   "or give 'package.module:attr' or 'file.py:attr')")
            return entry.load()
        where, _, attr = spec.rpartition(':')
        if not where or not attr:
            raise LawSpecError(f"spec {spec!r} must be 'package.module:attr' or 'file.py:attr'")
        if where.endswith('.py'):
            module = _load_file(Path(where))
        else:
            module = importlib.import_module(where)
        obj = module
        for part in attr.split('.'):
            obj = getattr(obj, part)
        return obj
    except LawSpecError:
        raise
    except AttributeError as err:
        raise LawSpecError(f'{spec!r}: {err}') from err
    except Exception as err:  # noqa: BLE001 - a user's module may raise anything on import
        raise LawSpecError(f'{spec!r} does not import: {type(err).__name__}: {err}') from err
