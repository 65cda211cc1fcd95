"""In-process closed loop: plant, encoders, observer and supervisor, with the graph's timing.

Sample k at t_k = k dt (integer nanoseconds, as the ROS stamps carry it):
1. the plant's angles are read by the encoders -> y_k; the voltage applied over
   [t_{k-1}, t_k] goes with them (0 V before the first command);
2. the observer advances to t_k with y_k and that voltage -> estimate xhat_k;
3. the supervisor turns (t_k, xhat_k) into the command V_k;
4. the amplifier applies sat(V_k) over [t_k, t_{k+1}] (zero-order hold).

This is exactly what the lockstep graph does, message for message, so the two give the
same trajectory; it is deterministic and many times faster than real time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
import hashlib
import math
from typing import Any, cast
import warnings

import numpy as np

from pendubot_controller.own_controller import OwnController
from pendubot_controller.supervisor import PHASES, Supervisor, SupervisorSettings
from pendubot_model.model import HANGING, NOMINAL, PendubotParams
from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV, SAMPLE_RATE_HZ, sample_period_ns
from pendubot_observer.high_gain_observer import DEFAULT_EPSILON, HighGainObserver
from pendubot_sim.effects import RIG_DEFAULTS, PlantEffects, RigSettings, build_rig
from pendubot_sim.encoders import Encoders
from pendubot_sim.plant import Plant

#: The states Trajectory keeps in columns of their own (the built-in laws' names).
BUILT_IN_STATES = ('sigma', 'zeta')
State = tuple[float, float, float, float]
#: The first half of a sample: (t [s], x (4,), y (2,), xhat (4,)).
Observation = tuple[float, State, tuple[float, float], State]
#: The second half: (V_k [V], u_law [V], the law's states by name).
Command = tuple[float, float, dict[str, float]]
#: A whole sample: (t, x, y, xhat, V_k, the voltage applied over [t_k, t_k+1], u_law,
#: states).
Sample = tuple[float, State, tuple[float, float], State, float, float, float,
               dict[str, float]]


@dataclass(frozen=True)
class LoopConfig:
    """One closed-loop run.

    duration [s], rate_hz [Hz]; plant: the true arm (nominal unless changed);
    x0: (4,) initial state [rad, rad/s]; counts_per_rev: encoder resolution, or None for
    exact angles; epsilon: observer time scale [s], or None for ideal velocities (the true
    state); hidden_torque: plant-side disturbance [V] unknown to everything else;
    encoder_zero_offset: (2,) the encoders' zero relative to x0's angles [rad] (the angle
    read as zero counts is x0 angle + offset).
    rig: the rig effects (`RigSettings`, named, defaulted and ranged as the sim's parameters,
    declared once in pendubot_sim.effects.RIG_SPECS; all off): viscous, coulomb,
    static_friction (2,) per joint, th_scale (5,) on the plant's th_i (the controller and
    observer keep the nominal model), amplifier_time_constant [s], delay_samples, dac_bits,
    torque_noise [V], pulse_amplitude [V], pulse_width [s], pulse_interval [s],
    effects_seed; ``with_changes`` sets them by name.
    controller: None for the lab's supervisor (``supervisor``), or the spec of a whole
    controller of one's own that replaces it (`own_controller`: an entry-point name of
    ``pendubot_controller.controllers``, ``package.module:attr`` or ``path/file.py:attr``,
    a class or factory called once per run); of ``supervisor`` it then takes only the
    disturbance (``disturbance_voltage``, ``disturbance_in_swing_up``).
    """

    duration: float = 10.0
    rate_hz: float = SAMPLE_RATE_HZ
    supervisor: SupervisorSettings = field(default_factory=SupervisorSettings)
    plant: PendubotParams = NOMINAL
    x0: tuple[float, float, float, float] = (HANGING[0], 0.0, HANGING[1], 0.0)
    counts_per_rev: int | None = ENCODER_COUNTS_PER_REV
    epsilon: float | None = DEFAULT_EPSILON
    hidden_torque: float = 0.0
    encoder_zero_offset: tuple[float, float] = (0.0, 0.0)
    rig: RigSettings = RigSettings()
    controller: str | None = None

    def true_rig(self) -> tuple[PendubotParams, PlantEffects]:
        """The true arm (plant with the rig's friction and th_scale) and its effects;
        ValueError if a rig setting is out of the sim's range."""
        return build_rig(self.plant, asdict(self.rig))

    def setting(self, name: str) -> object:
        """A setting by name: a rig setting's (`RIG_SPECS`) from ``rig``, any other field."""
        return getattr(self.rig if name in RIG_DEFAULTS else self, name)

    def with_changes(self, **changes: Any) -> LoopConfig:
        """This run with settings changed by name: a rig setting's name (``delay_samples``,
        ``viscous``, ... as `RIG_SPECS`) changes ``rig``, any other a field of its own."""
        rig = {name: changes.pop(name) for name in list(changes) if name in RIG_DEFAULTS}
        if rig:
            changes['rig'] = replace(self.rig, **rig)
        return replace(self, **changes) if changes else self


@dataclass
class Trajectory:
    """Recorded run, one row per sample k (N samples).

    t: (N,) [s]; x: (N, 4) true state; y: (N, 2) measured angles; xhat: (N, 4) estimate;
    voltage: (N,) command V_k [V]; applied: (N,) amplifier output over [t_k, t_k+1] [V];
    u_law: (N,) law output before the disturbance [V]; phase: (N,) index into PHASES;
    sigma, zeta: (N,) the built-in laws' states (nan outside balance or the law);
    law_state: name -> (N,) any other state a balance law reports by name (nan where it
    reports none).
    With a controller of one's own (`LoopConfig.controller`): u_law its output, sigma and
    zeta nan, phase the index of its ``phase`` attribute or -1 (`own_controller`), and
    controller_faults the samples whose output was 0 V because it raised or returned no
    number.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    xhat: np.ndarray
    voltage: np.ndarray
    applied: np.ndarray
    u_law: np.ndarray
    phase: np.ndarray
    sigma: np.ndarray
    zeta: np.ndarray
    law_state: dict[str, np.ndarray] = field(default_factory=dict)
    controller_faults: int = 0

    def digest(self) -> str:
        """SHA-256 of every array's bytes: equal digests mean bit-identical runs."""
        h = hashlib.sha256()
        for name in ('t', 'x', 'y', 'xhat', 'voltage', 'applied', 'u_law', 'phase', 'sigma',
                     'zeta'):
            h.update(np.ascontiguousarray(getattr(self, name), dtype=float).tobytes())
        for name in sorted(self.law_state):
            h.update(name.encode())
            h.update(np.ascontiguousarray(self.law_state[name], dtype=float).tobytes())
        return h.hexdigest()

    def catch_time(self) -> float | None:
        """Time [s] of the first balance sample, or None if the arm was never caught."""
        idx = np.flatnonzero(self.phase == PHASES.index('balance'))
        return float(self.t[idx[0]]) if idx.size else None


class LoopRun:
    """One run of the closed loop, one sample at a time: what `simulate` runs, and what a
    caller that decides between samples (an environment that learns) steps itself.

    ``controller`` is the object that turns (t, xhat) into the command: the lab's
    `Supervisor`, or the `OwnController` of ``config.controller``. ``samples`` is the number
    of samples of ``config.duration``; `sample` runs the next one.
    """

    def __init__(self, config: LoopConfig) -> None:
        self.config = config
        self._dt_ns = sample_period_ns(config.rate_hz)
        self.dt = self._dt_ns * 1e-9
        self.samples = int(round(config.duration / self.dt)) + 1
        true_params, effects = config.true_rig()
        self.plant = Plant(true_params, config.x0, config.hidden_torque, effects)
        zero = (config.x0[0] + config.encoder_zero_offset[0],
                config.x0[2] + config.encoder_zero_offset[1])
        self._read = (Encoders(config.counts_per_rev, zero).read if config.counts_per_rev
                      else None)
        self._estimate = (HighGainObserver(NOMINAL, config.epsilon).step if config.epsilon
                          else None)
        self.own = None if config.controller is None else OwnController(
            config.controller, config.supervisor.disturbance_voltage,
            config.supervisor.disturbance_in_swing_up)
        self.controller: Supervisor | OwnController = (
            Supervisor(config.supervisor, NOMINAL, sample_period=self.dt) if self.own is None
            else self.own)
        self.observe, self.command, self.sample = self._sampler()

    @property
    def k(self) -> int:
        """Index of the next sample."""
        return cast(int, self._next[0])

    @property
    def applied(self) -> float:
        """The voltage applied over the interval after the last sample run [V] (0 before)."""
        return self._next[1]

    def _sampler(self) -> tuple[Callable[[], Observation], Callable[[float, State], Command],
                                Callable[[], Sample]]:
        """(`observe`, `command`, `sample`), closures over the loop's parts.

        ``observe()``: the first half of sample k: (t [s], true state x (4,) at t, encoder
        angles y (2,), the observer's estimate xhat (4,)). ``command(t, xhat)``: its second
        half: the controller's (command V_k [V], law output u_law [V], the law's states by
        name), V_k applied over [t_k, t_k+1] (`applied`); then k + 1 is next. ``sample()``:
        both, ``(t, x, y, xhat, V_k, applied, u_law, states)``.
        """
        dt_ns, dt, plant = self._dt_ns, self.dt, self.plant
        read, estimate, control = self._read, self._estimate, self.controller.step
        step = plant.step
        nxt = self._next = [0, 0.0]

        def observe() -> Observation:
            k, applied = nxt
            t = k * dt_ns * 1e-9
            x = plant.x
            y = read(x[0], x[2]) if read is not None else (x[0], x[2])
            xhat = (estimate(t, y, applied) if estimate is not None
                    else (y[0], x[1], y[1], x[3]))
            return t, x, y, xhat

        def command(t: float, xhat: State) -> Command:
            voltage, u_law, _, state = control(t, xhat)
            nxt[0], nxt[1] = nxt[0] + 1, step(voltage, dt)
            return voltage, u_law, state

        def sample() -> Sample:  # observe() and command() written out: the hot path
            k, applied = nxt
            t = k * dt_ns * 1e-9
            x = plant.x
            y = read(x[0], x[2]) if read is not None else (x[0], x[2])
            xhat = (estimate(t, y, applied) if estimate is not None
                    else (y[0], x[1], y[1], x[3]))
            voltage, u_law, _, state = control(t, xhat)
            nxt[0] = k + 1
            nxt[1] = applied = step(voltage, dt)
            return t, x, y, xhat, voltage, applied, u_law, state

        return observe, command, sample


def simulate(config: LoopConfig = LoopConfig(),
             on_sample: Callable[[int, Any], None] | None = None,
             progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run the closed loop for config.duration and return the trajectory.

    on_sample(k, supervisor) is called before sample k is processed (e.g. to change a
    setting mid-run, as a parameter change would; with ``config.controller`` it gets that
    controller's object); progress(k, n) now and then. A controller of one's own that
    faults gets 0 V for the sample (counted in ``controller_faults``; the first fault is
    warned of).
    """
    run = LoopRun(config)
    n = run.samples
    own = run.own
    supervisor = run.controller
    sample = run.sample
    phase_index = {phase: i for i, phase in enumerate(PHASES)} | {None: -1}
    rows: list[tuple[float, ...]] = []
    append = rows.append
    other_states: dict[str, dict[int, float]] = {}
    nan = math.nan
    for k in range(n):
        if on_sample is not None:
            on_sample(k, supervisor if own is None else own.controller)
        t, x, y, xhat, voltage, applied, u_law, state = sample()
        append((t, *x, *y, *xhat, voltage, applied, u_law, phase_index[supervisor.phase],
                state.get('sigma', nan), state.get('zeta', nan)))
        if len(state) > ('sigma' in state) + ('zeta' in state):
            for name, value in state.items():
                if name not in BUILT_IN_STATES:
                    other_states.setdefault(name, {})[k] = float(value)
        if progress is not None and k % 5000 == 0:
            progress(k, n)
    table = np.array(rows, dtype=float).reshape(n, 17)
    law_state = {}
    for name, values in other_states.items():
        column = law_state[name] = np.full(n, math.nan)
        column[list(values)] = list(values.values())
    faults = 0 if own is None else own.faults
    if own is not None and faults:
        warnings.warn(f'{own.first_fault}: taken as 0 V ({faults} such samples in the run)',
                      stacklevel=2)
    return Trajectory(table[:, 0], table[:, 1:5], table[:, 5:7], table[:, 7:11], table[:, 11],
                      table[:, 12], table[:, 13], table[:, 14].astype(int), table[:, 15],
                      table[:, 16], law_state, faults)
