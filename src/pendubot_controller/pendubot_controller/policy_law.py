"""A balance law that runs a saved policy: a small multilayer perceptron in an .npz file.

The law ``policy`` (parameter ``law.policy_file``) reads the file once, when it is built,
and then maps, at each sample,

    x = ((e1, e2, e3, e4, u_prev) - input_mean) / input_scale
    h_0 = x,  h_{i+1} = act(W_i h_i + b_i)  (hidden layers),  z = W_n h_n + b_n
    u_law = action_scale * tanh(z)   (or z, with ``squash`` false)

and holds each u_law for ``hold_samples`` samples (a policy trained with the
environment's ``frame_skip`` = hold_samples acts as it was trained: at the samples where the
environment took its actions).

e = (q1 - q1_ref, q1dot, q2 - q2_ref, q2dot) [rad, rad/s] the balance error and u_prev
[V] the law's own previous output (the holding voltage u_e before the first): entries 4-8
of `PendubotLab-v0`'s observation, so a policy trained there runs here with the same bits.

The file (`FORMAT`): ``format`` = 'pendubot-mlp-1'; ``weights_0, biases_0, ...,
weights_n, biases_n``: layer i's (out_i, in_i) and (out_i,) arrays, in_0 = 5, out_n = 1;
``activation``: 'tanh' or 'relu' (hidden layers); ``input_mean``, ``input_scale``: (5,);
``action_scale`` [V]; ``squash``: 0 or 1; ``hold_samples``: an integer in 1..`MAX_HOLD`
(1 if absent). Anything else in it is kept as ``metadata``.

The arithmetic is plain Python floats, each sum in index order: the same bits on every
machine, whatever BLAS or SIMD it has (a few hundred microseconds a sample for two hidden
layers of 32).
"""

from __future__ import annotations

from collections.abc import Mapping
import math
from pathlib import Path
from typing import Any, ClassVar
import zipfile

import numpy as np

from pendubot_controller.law_api import BalanceLaw, Error, LawContext
from pendubot_model.param_spec import ParamSpec, ParamValue

FORMAT = 'pendubot-mlp-1'
#: The policy's input: the balance error (4) and the previous output (1).
INPUT_SIZE = 5
ACTIVATIONS = ('tanh', 'relu')
#: Largest layer the law accepts (rows or columns): a larger one is not a balance law's.
MAX_WIDTH = 256
#: Most samples a policy may hold its output for (0.2 s at the lab's 500 Hz).
MAX_HOLD = 100

Layer = tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]


class PolicyFileError(ValueError):
    """A policy file that is missing, not a policy, or of the wrong sizes."""


def _array(data: Any, name: str, path: Path) -> np.ndarray:
    if name not in data:
        raise PolicyFileError(f'{path}: no {name!r} in the policy file')
    value = np.asarray(data[name])
    if value.dtype.kind not in 'fiu' or not np.all(np.isfinite(value)):
        raise PolicyFileError(f'{path}: {name!r} must hold finite numbers')
    return value.astype(float)


class Policy:
    """An MLP read from a policy file (module docstring); `output` is its forward pass.

    layers: ((W rows, b), ...) as nested tuples of floats; input_mean, input_scale: (5,);
    action_scale [V]; squash: tanh on the output; metadata: the file's other entries.
    """

    def __init__(self, path: str | Path) -> None:
        if not str(path):
            raise PolicyFileError('no policy file: set law.policy_file to the path of one')
        path = Path(path)
        if not path.is_file():
            raise PolicyFileError(f'policy file {str(path)!r} does not exist')
        try:
            with np.load(path, allow_pickle=False) as data:
                self._read(data, path)
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
            if isinstance(err, PolicyFileError):
                raise
            raise PolicyFileError(f'{path}: not a policy file ({type(err).__name__}: '
                                  f'{err})') from err

    def _read(self, data: Any, path: Path) -> None:
        fmt = str(data['format']) if 'format' in data else None
        if fmt != FORMAT:
            raise PolicyFileError(f'{path}: format {fmt!r}, expected {FORMAT!r}')
        activation = str(data['activation']) if 'activation' in data else 'tanh'
        if activation not in ACTIVATIONS:
            raise PolicyFileError(f'{path}: activation {activation!r}, one of {ACTIVATIONS}')
        layers: list[Layer] = []
        width = INPUT_SIZE
        while f'weights_{len(layers)}' in data:
            i = len(layers)
            w, b = _array(data, f'weights_{i}', path), _array(data, f'biases_{i}', path)
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise PolicyFileError(
                    f'{path}: layer {i} takes {w.shape[1] if w.ndim == 2 else "?"} inputs '
                    f'with biases of shape {b.shape}; it must take {width} (the policy '
                    f'input is {INPUT_SIZE}: the error and the previous output)')
            if max(w.shape) > MAX_WIDTH:
                raise PolicyFileError(f'{path}: layer {i} is wider than {MAX_WIDTH}')
            layers.append((tuple(tuple(float(v) for v in row) for row in w),
                           tuple(float(v) for v in b)))
            width = w.shape[0]
        if not layers or width != 1:
            raise PolicyFileError(f'{path}: the policy must end in one output (the voltage), '
                                  f'it has {width if layers else "no layers"}')
        mean = _array(data, 'input_mean', path) if 'input_mean' in data else np.zeros(5)
        scale = _array(data, 'input_scale', path) if 'input_scale' in data else np.ones(5)
        if mean.shape != (INPUT_SIZE,) or scale.shape != (INPUT_SIZE,) or np.any(scale <= 0):
            raise PolicyFileError(f'{path}: input_mean and input_scale must be ({INPUT_SIZE},)'
                                  ', the scales > 0')
        self.layers = tuple(layers)
        self.input_mean = tuple(float(v) for v in mean)
        self.input_scale = tuple(float(v) for v in scale)
        self.action_scale = float(_array(data, 'action_scale', path)) \
            if 'action_scale' in data else 10.0
        self.squash = bool(_array(data, 'squash', path)) if 'squash' in data else True
        self.activation = activation
        hold = _array(data, 'hold_samples', path) if 'hold_samples' in data else np.ones(())
        if hold.shape != () or hold != int(hold) or not 1 <= int(hold) <= MAX_HOLD:
            raise PolicyFileError(f'{path}: hold_samples must be one integer in 1..{MAX_HOLD}, '
                                  f'got {hold.tolist()!r}')
        self.hold_samples = int(hold)
        known = {'format', 'activation', 'input_mean', 'input_scale', 'action_scale', 'squash',
                 'hold_samples'}
        self.metadata = {k: data[k].tolist() for k in data.files
                         if k not in known and not k.startswith(('weights_', 'biases_'))}

    def output(self, x: tuple[float, float, float, float, float]) -> float:
        """u [V] for the input x: (5,) = (e1, e2, e3, e4, u_prev)."""
        h = tuple((v - m) / s for v, m, s in zip(x, self.input_mean, self.input_scale,
                                                 strict=True))
        relu = self.activation == 'relu'
        last = len(self.layers) - 1
        for i, (rows, biases) in enumerate(self.layers):
            out = []
            for row, b in zip(rows, biases, strict=True):
                s = b
                for w, v in zip(row, h, strict=True):
                    s += w * v
                out.append(s if i == last else (s if s > 0.0 else 0.0) if relu
                           else math.tanh(s))
            h = tuple(out)
        z = h[0]
        return self.action_scale * math.tanh(z) if self.squash else self.action_scale * z


class PolicyLaw(BalanceLaw):
    """The law ``policy``: u_law from the policy in ``policy_file`` (module docstring).

    Its first sample holds: at the catch it outputs the holding voltage u_e, after a live
    switch the output it was matched to (bumpless); from the next sample on, the policy
    runs on (e, u_prev), its output held for the file's ``hold_samples`` samples.
    `PendubotLab-v0` starts its balance episodes the same way (the catch sample at u_e,
    the policy's first action at the sample after), so a policy runs here as it was
    trained.
    """

    parameters: tuple[ParamSpec, ...] = (
        ParamSpec('policy_file', '', 'policy file (.npz, format pendubot-mlp-1) the law runs'),)

    #: The file a subclass runs, as a law without parameters (``parameters = ()``), e.g.
    #: ``file = Path(__file__).with_name('my_policy.npz')``; None: ``law.policy_file``.
    file: ClassVar[Path | None] = None

    @classmethod
    def policy_path(cls, values: Mapping[str, ParamValue]) -> str:
        """The file the law runs: the class's ``file``, or the parameter ``policy_file``."""
        return str(cls.file) if cls.file is not None else str(values.get('policy_file', ''))

    @classmethod
    def check_parameters(cls, values: Mapping[str, ParamValue]) -> None:
        """PolicyFileError (a ValueError) if the file the law would run is not a policy
        file: at once, when the file is named."""
        Policy(cls.policy_path(values))

    def __init__(self, context: LawContext, **params: ParamValue) -> None:
        super().__init__(context, **params)
        self.policy = Policy(self.policy_path(params))
        self._previous = context.u_e
        self._hold = True
        #: Samples the current output is still held for.
        self._held_for = 0

    def output(self, e: Error) -> float:
        if self._hold or self._held_for:
            return self._previous
        return self.policy.output((e[0], e[1], e[2], e[3], self._previous))

    def step(self, e: Error, dt: float) -> float:
        if self._hold:
            self._hold = False
            self._held_for = 0
            return self._previous
        if self._held_for:
            self._held_for -= 1
            return self._previous
        u = self._previous = self.policy.output((e[0], e[1], e[2], e[3], self._previous))
        self._held_for = self.policy.hold_samples - 1
        return u

    def advance(self, e: Error, dt: float) -> None:
        self.step(e, dt)

    def match_output(self, u: float, e: Error) -> None:
        self._previous = u
        self._hold = True


#: The shipped balance policy that the law ``sac_balance`` runs: SAC on `PendubotLab-v0`
#: (examples/pendubot_learning/train_sac.py; its seed and command are in the file).
SAC_BALANCE_FILE = Path(__file__).with_name('policies') / 'sac_balance.npz'


class SacBalanceLaw(PolicyLaw):
    """The law ``sac_balance``: `PolicyLaw` on the shipped `SAC_BALANCE_FILE`, with no
    parameters of its own (docs/learning.md gives its scorecard)."""

    file = SAC_BALANCE_FILE
    parameters: tuple[ParamSpec, ...] = ()


def save_policy(path: str | Path, layers: list[tuple[np.ndarray, np.ndarray]],
                activation: str = 'tanh', input_mean: np.ndarray | None = None,
                input_scale: np.ndarray | None = None, action_scale: float = 10.0,
                squash: bool = True, hold_samples: int = 1, **metadata: Any) -> None:
    """Write a policy file: ``layers`` [(W (out, in), b (out,)), ...] (module docstring)."""
    arrays: dict[str, Any] = {'format': np.array(FORMAT), 'activation': np.array(activation),
                              'action_scale': np.array(float(action_scale)),
                              'squash': np.array(int(squash)),
                              'hold_samples': np.array(int(hold_samples))}
    for i, (w, b) in enumerate(layers):
        arrays[f'weights_{i}'] = np.asarray(w, dtype=float)
        arrays[f'biases_{i}'] = np.asarray(b, dtype=float)
    if input_mean is not None:
        arrays['input_mean'] = np.asarray(input_mean, dtype=float)
    if input_scale is not None:
        arrays['input_scale'] = np.asarray(input_scale, dtype=float)
    arrays.update({k: np.asarray(v) for k, v in metadata.items()})
    with open(path, 'wb') as f:
        np.savez(f, **arrays)
    Policy(path)  # what it wrote loads
