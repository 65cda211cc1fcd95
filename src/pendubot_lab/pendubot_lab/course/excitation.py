"""Excitation of the hanging arm for identification: a chirp, a PRBS or steps of voltage,
within safe limits, and the recording a student fits the arm's parameters to.

Each kind is a controller of one's own (`pendubot_controller.own_controller`: a class
made with no arguments, ``update(t, xhat) -> V``), so the same object runs in-process
(`excite`, `closed_loop.LoopConfig.controller`) and on the graph (the controller host,
`host_command`), with the same bits in lockstep. Safe limits, for every kind:

- the voltage is clipped to +-`VOLTAGE_LIMIT` (the amplifier would allow 10 V);
- the excitation stops for good (0 V from then on; ``stopped_at`` says when) once link 1
  leaves `Q1_BAND` of hanging or link 2 leaves `Q2_BAND` of link 1 (estimates, wrapped):
  the arm then swings out freely, which is data too.

The amplitudes are the hanging arm's: link 1 swings by about +-0.3 rad, link 2 by about
+-0.6 rad, far from upright. Times t [s]; voltages [V]; states (4,) [q1, q1dot, q2, q2dot]
in rad, rad/s.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
import shlex
import sys

import numpy as np

from pendubot_lab.course.student_rig import StudentRig, rig_loop_config
from pendubot_lab.loop.closed_loop import LoopConfig, Trajectory, simulate
from pendubot_model.model import wrap_angle

#: [V] the largest excitation voltage (clipped).
VOLTAGE_LIMIT = 1.5
#: [rad] the excitation stops once |q1 + pi/2| exceeds this ...
Q1_BAND = 1.0
#: [rad] ... or |q2| exceeds this.
Q2_BAND = 1.5
#: [s] the default length of an excitation run.
DURATION = 40.0


class Excitation:
    """The safe limits around an open-loop voltage signal `signal(t)` [V] (subclasses)."""

    kind = ''

    def __init__(self) -> None:
        #: [s] when the arm left the band (None while it has not).
        self.stopped_at: float | None = None

    def signal(self, t: float) -> float:
        raise NotImplementedError

    def update(self, t: float, xhat: np.ndarray) -> float:
        """The command [V] at t [s] for the estimate xhat (4,)."""
        if self.stopped_at is None and (abs(wrap_angle(float(xhat[0]) + math.pi / 2)) > Q1_BAND
                                        or abs(wrap_angle(float(xhat[2]))) > Q2_BAND):
            self.stopped_at = t
        if self.stopped_at is not None:
            return 0.0
        return min(max(self.signal(t), -VOLTAGE_LIMIT), VOLTAGE_LIMIT)


class Chirp(Excitation):
    """A linear chirp of `AMPLITUDE` from `F0` to `F1` [Hz] over `SWEEP` [s], repeated."""

    kind = 'chirp'
    AMPLITUDE, F0, F1, SWEEP = 0.2, 0.2, 3.0, 20.0

    def signal(self, t: float) -> float:
        s = t % self.SWEEP
        rate = (self.F1 - self.F0) / self.SWEEP
        return self.AMPLITUDE * math.sin(2.0 * math.pi * (self.F0 * s + 0.5 * rate * s * s))


class Prbs(Excitation):
    """A pseudo-random binary sequence: +-`AMPLITUDE`, the sign drawn anew every `CLOCK`
    [s] (a fixed PCG64 sequence of seed `SEED`: the same on every machine)."""

    kind = 'prbs'
    AMPLITUDE, CLOCK, SEED = 0.25, 0.1, 1250

    def __init__(self) -> None:
        super().__init__()
        self._signs = np.where(np.random.default_rng(self.SEED).random(4096) < 0.5, -1.0, 1.0)

    def signal(self, t: float) -> float:
        return self.AMPLITUDE * float(self._signs[int(t / self.CLOCK) % self._signs.size])


class Steps(Excitation):
    """Steps through `LEVELS` [V], each held `HOLD` [s], repeated."""

    kind = 'steps'
    LEVELS = (0.4, -0.2, 0.6, 0.0, -0.6, 0.2, -0.4, 0.0)
    HOLD = 2.5

    def signal(self, t: float) -> float:
        return self.LEVELS[int(t / self.HOLD) % len(self.LEVELS)]


#: kind -> its excitation class (``lab rig --excite KIND``).
KINDS: dict[str, type[Excitation]] = {'chirp': Chirp, 'prbs': Prbs, 'steps': Steps}


def excitation_spec(kind: str) -> str:
    """The controller spec of the excitation ``kind`` (ValueError naming it if unknown)."""
    if kind not in KINDS:
        raise ValueError(f'excitation {kind!r}: use one of {", ".join(KINDS)}')
    return f'{__name__}:{KINDS[kind].__name__}'


def host_command(kind: str) -> str:
    """The starter's ``--controller-command`` that runs the excitation ``kind`` on the
    graph (the controller host)."""
    return (f'{shlex.quote(sys.executable)} -m pendubot_controller.controller_host '
            f'{excitation_spec(kind)}')


def excitation_config(rig: StudentRig, kind: str, duration: float = DURATION) -> LoopConfig:
    """The in-process run of the excitation ``kind`` on the student's ``rig`` for
    ``duration`` [s], from hanging at rest."""
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'duration {duration!r}: must be a positive number of seconds')
    return rig_loop_config(rig, LoopConfig(duration=duration,
                                           controller=excitation_spec(kind)))


def excite(rig: StudentRig, kind: str, duration: float = DURATION) -> Trajectory:
    """The excitation ``kind`` run in-process on ``rig`` for ``duration`` [s]."""
    return simulate(excitation_config(rig, kind, duration))


#: The recording's columns: time [s], the encoders' angles [rad], the applied voltage [V].
COLUMNS = ('t', 'q1', 'q2', 'voltage')


def recording(trajectory: Trajectory) -> np.ndarray:
    """(N, 4) [t, q1, q2, voltage]: what a student measures, sample k at t_k: the encoder
    angles y_k and the voltage applied over [t_k, t_k+1] (the amplifier's output)."""
    return np.column_stack([trajectory.t, trajectory.y, trajectory.applied])


def write_recording(trajectory: Trajectory, path: Path) -> Path:
    """Write `recording` to the CSV ``path`` with a header of `COLUMNS`; returns it."""
    path = Path(path)
    with path.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in recording(trajectory):
            writer.writerow([repr(float(v)) for v in row])
    return path


#: The same columns in the recorder's CSV (``--record DIR`` writes DIR.csv): the encoders'
#: angles y1, y2 and the voltage applied over [t_k, t_k+1].
RECORDER_COLUMNS = ('t', 'y1', 'y2', 'applied')


def read_recording(path: Path) -> np.ndarray:
    """(N, 4) [t, q1, q2, voltage] from a CSV of `write_recording`, or from the recorder's
    CSV (its `RECORDER_COLUMNS`; rows with a value missing, such as the last one's applied
    voltage, left out); ValueError naming the file and what is missing otherwise."""
    path = Path(path)
    with path.open(newline='') as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f'{path}: empty, expected the columns {", ".join(COLUMNS)}')
    header = [name.strip() for name in rows[0]]
    wanted = RECORDER_COLUMNS if 'y1' in header else COLUMNS
    missing = [c for c in wanted if c not in header]
    if missing:
        raise ValueError(f'{path}: no column(s) {missing}; it has {header}')
    index = [header.index(c) for c in wanted]
    try:
        data = np.array([[float(row[i]) for i in index] for row in rows[1:]], dtype=float)
    except (ValueError, IndexError) as err:
        raise ValueError(f'{path}: a row is not {len(header)} numbers ({err})') from None
    return data.reshape(-1, 4)[np.isfinite(data.reshape(-1, 4)).all(axis=1)]
