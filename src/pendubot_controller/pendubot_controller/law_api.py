"""The balance-law interface (docs/controllers.md): what a law is and how the lab builds it.

A balance law is a class (or any factory) called once per run as
``factory(context, **params)``: `LawContext` says what it is built for, ``params`` are the
values of the parameters it declares in its ``parameters`` attribute (a tuple of
`ParamSpec`; defaults, ranges and descriptions there, validated by the lab). The object
it returns has

- ``output(e) -> float``: u_law [V] at the error e = (q1 - q1_ref, q1dot, q2 - q2_ref,
  q2dot) [rad, rad/s], from its state at this sample;
- ``advance(e, dt) -> None``: its state moved on by dt [s];

and optionally ``step(e, dt)`` (``output`` then ``advance``, in one call), ``match_output(u,
e)`` (set its state so that ``output(e) == u``: the switch into this law is bumpless),
``state() -> dict[str, float]`` (its internal states by name, recorded and shown live) and
``set_parameters(**values) -> bool`` (take new parameter values live, True if it did;
otherwise the lab builds it again and matches its output). The factory may also have
``check_parameters(values)``, called with every set of its values the lab is given (at
start-up, on a live change, before the change's work): it raises ValueError, with the
reason, for values it cannot be built with, and must be quick (a file's header read, not a
design). `BalanceLaw` is a base class
with those defaults.

The supervisor keeps the swing-up, the catch, the disturbance, saturation, fall detection
and recovery around any law, exactly as for the built-in ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache
import math
from numbers import Real
import re
from typing import Any

from pendubot_controller.gains import BalanceGains, design_gains, thesis_gains
from pendubot_controller.law_registry import LAW_GROUP, LawSpecError, load_object
from pendubot_model.model import THESIS_TARGET_Q1, PendubotParams
from pendubot_model.param_spec import ParamSpec, ParamValue

#: The balance error e = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot) [rad, rad/s].
Error = tuple[float, float, float, float]
LawFactory = Callable[..., Any]
#: What a law's state may be called: letters, digits and underscores.
STATE_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


@dataclass(frozen=True)
class LawContext:
    """What a balance law is built for, once per run.

    target: (2,) (q1_ref, q2_ref) [rad]; u_e: the equilibrium (holding) voltage there [V];
    model: the nominal model the lab's controller uses; dt: the sample period [s];
    gains: the gains of the run's gain_source (K (4,), K_a (5,), h (4,), k; see
    pendubot_controller.gains); model_gains: designed from the model for the target;
    thesis_gains: the thesis's Appendix A values, or None away from its 75 deg target.
    """

    target: tuple[float, float]
    u_e: float
    model: PendubotParams
    dt: float
    gains: BalanceGains
    model_gains: BalanceGains
    thesis_gains: BalanceGains | None


def make_context(gains: BalanceGains, model: PendubotParams, dt: float) -> LawContext:
    """The context of a law balancing at ``gains.q_ref`` with the run's ``gains``."""
    q1_ref = float(gains.q_ref[0])
    model_gains = gains if gains.source == 'model' else design_gains(q1_ref, model)
    thesis = None
    if abs(q1_ref - THESIS_TARGET_Q1) <= 1e-9:
        thesis = gains if gains.source == 'thesis' else thesis_gains(model)
    return LawContext((q1_ref, float(gains.q_ref[1])), float(gains.u_e), model, float(dt),
                      gains, model_gains, thesis)


class BalanceLaw:
    """Base of a balance law: the optional methods' defaults (see the module docstring).

    A subclass sets ``parameters`` (its ParamSpecs), takes ``(context, **params)`` in
    ``__init__`` and writes ``output`` and, if it has a state, ``advance``, ``state`` and
    ``match_output``.
    """

    parameters: tuple[ParamSpec, ...] = ()

    def __init__(self, context: LawContext, **params: ParamValue) -> None:
        self.context = context
        self.params = dict(params)

    def output(self, e: Error) -> float:
        raise NotImplementedError

    def advance(self, e: Error, dt: float) -> None:
        pass

    def step(self, e: Error, dt: float) -> float:
        """``output(e)``, then ``advance(e, dt)``: u_k [V]."""
        u = self.output(e)
        self.advance(e, dt)
        return u

    def match_output(self, u: float, e: Error) -> None:
        pass

    def state(self) -> dict[str, float]:
        return {}

    def set_parameters(self, **values: ParamValue) -> bool:
        return False


@lru_cache(maxsize=64)
def law_factory(spec: str) -> LawFactory:
    """The factory that ``spec`` names (a registered name, ``module:attr`` or
    ``file.py:attr``; cached per spec). LawSpecError if it is unknown, does not import or
    is not callable, or its ``parameters`` are not ParamSpecs."""
    factory = load_object(spec, LAW_GROUP)
    if not callable(factory):
        raise LawSpecError(f'{spec!r} is a {type(factory).__name__}, not a law class or factory')
    declared = getattr(factory, 'parameters', ())
    if not isinstance(declared, (tuple, list)) or not all(
            isinstance(p, ParamSpec) for p in declared):
        raise LawSpecError(f'{spec!r}: parameters must be a tuple of ParamSpec')
    names = [p.name for p in declared]
    bad = [n for n in names if not STATE_NAME.match(n)] + sorted(
        {n for n in names if names.count(n) > 1})
    if bad:
        raise LawSpecError(f'{spec!r}: bad or repeated parameter names {bad}')
    return factory


def law_parameters(spec: str) -> tuple[ParamSpec, ...]:
    """The parameters ``spec``'s law declares (LawSpecError as `law_factory`)."""
    return tuple(getattr(law_factory(spec), 'parameters', ()))


def laws_parameters(laws: Iterable[str]) -> dict[str, ParamSpec]:
    """name -> the parameter of that name that the laws ``laws`` declare: the first law's
    that declares it (a name several laws declare is one parameter); a law that does not
    load is skipped."""
    found: dict[str, ParamSpec] = {}
    for law in laws:
        try:
            declared = law_parameters(law)
        except ValueError:
            continue
        for p in declared:
            found.setdefault(p.name, p)
    return found


def law_values(spec: str, given: Mapping[str, ParamValue]) -> dict[str, ParamValue]:
    """The values of every parameter of ``spec``'s law: ``given`` over the defaults.

    ValueError naming the parameter for a value out of its declared range or choices, a
    name the law does not declare, or values its ``check_parameters`` refuses.
    """
    declared = {p.name: p for p in law_parameters(spec)}
    unknown = sorted(set(given) - set(declared))
    if unknown:
        raise ValueError(f'law {spec!r} has no parameter(s) {unknown}; it declares '
                         f'{sorted(declared) or "none"}')
    values = {}
    for name, p in declared.items():
        value = p.coerce(given.get(name, p.default))
        p.check(value)
        values[name] = value
    check = getattr(law_factory(spec), 'check_parameters', None)
    if check is not None:
        try:
            check(values)
        except ValueError as err:
            raise ValueError(f'law {spec!r}: {err}') from err
    return values


def build_law(spec: str, context: LawContext, values: Mapping[str, ParamValue]) -> Any:
    """A new instance of ``spec``'s law; LawSpecError with the reason if it cannot be built
    or lacks ``output``, or its ``state()`` is not a mapping of names to numbers."""
    factory = law_factory(spec)
    try:
        law = factory(context, **values)
    except Exception as err:  # noqa: BLE001 - a user's law may raise anything
        raise LawSpecError(f'law {spec!r} does not construct: {type(err).__name__}: {err}'
                           ) from err
    if not callable(getattr(law, 'output', None)):
        raise LawSpecError(f'law {spec!r} built a {type(law).__name__} without output(e)')
    check_state(spec, law_state(law))
    return law


def law_state(law: Any) -> dict[str, float]:
    """``law.state()`` or {} for a law without one."""
    state = getattr(law, 'state', None)
    return state() if state is not None else {}


def check_state(spec: str, state: object) -> None:
    """LawSpecError unless ``state`` maps state names to real numbers."""
    if not isinstance(state, Mapping):
        raise LawSpecError(f'law {spec!r}: state() must return a dict, got {state!r}')
    for name, value in state.items():
        if not isinstance(name, str) or not STATE_NAME.match(name):
            raise LawSpecError(f'law {spec!r}: state name {name!r} is not an identifier')
        if isinstance(value, bool) or not isinstance(value, Real):
            raise LawSpecError(f'law {spec!r}: state {name!r} must be a number, got {value!r}')


def finite_output(u: object) -> float:
    """u as a float; ValueError unless it is a finite real number."""
    if isinstance(u, bool) or not isinstance(u, Real) or not math.isfinite(u):
        raise ValueError(f'the law returned {u!r}, not a finite voltage')
    return float(u)
