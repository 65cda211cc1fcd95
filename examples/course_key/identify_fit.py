"""The key to the ``identify`` exercise: a least-squares fit of th1..th5 and the joints'
friction to excitation recordings, in the parameter-linear form of the model.

    python examples/course_key/identify_fit.py chirp.csv prbs.csv steps.csv -o fit.yaml

The equations of motion (docs/design.md) written with the momenta p = D(q) qdot:

    dp1/dt + th4 g0 cos q1 + th5 g0 cos(q1 + q2) + fv1 q1dot + fc1 sign(q1dot) = V
    dp2/dt + th3 sin q2 q1dot (q1dot + q2dot) + th5 g0 cos(q1 + q2)
        + fv2 q2dot + fc2 sign(q2dot) = 0
    p1 = th1 q1dot + th2 (q1dot + q2dot) + th3 cos q2 (2 q1dot + q2dot)
    p2 = th2 (q1dot + q2dot) + th3 cos q2 q1dot

are linear in (th1..th5, fv1, fc1, fv2, fc2). Both sides are passed through the same
low-pass filter F (4th-order Butterworth at `FIT_CUTOFF`, zero phase), so dp/dt becomes
d/dt F[p]: only velocities are needed, never accelerations, and F removes the encoders'
quantisation where the equations have no signal. The velocities come from the angles
smoothed at `SMOOTH_CUTOFF`. The encoders' unknown zeros (within a count or two) enter as
cos(q + o) = cos q - o sin q: two more unknowns, th4 o1 and th5 (o1 + o2). The unactuated
second row fixes th2, th3, th5 and the elbow's friction relative to each other; the first
row, with the voltage, fixes the scale. Every row of both equations at every sample (the
first and last second of each recording left out, the filter's edges) goes into one
least-squares problem.

The voltage is the amplifier's output held over [t_k, t_k+1]; at t_k it is taken as the
mean of the samples before and after (the hold's centre).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
import sys

import numpy as np
from scipy.signal import butter, filtfilt
import yaml

from pendubot_lab.course.excitation import read_recording
from pendubot_model.model import NOMINAL

#: [Hz] the angles are smoothed at this before they are differentiated.
SMOOTH_CUTOFF = 8.0
#: [Hz] the filter F applied to both sides of the equations.
FIT_CUTOFF = 3.0
#: [s] left out at each end of a recording (the filters' edges).
EDGE = 1.0
G0 = NOMINAL.g0
#: The unknowns, in the regressor's column order.
UNKNOWNS = ('th1', 'th2', 'th3', 'th4', 'th5', 'fv1', 'fc1', 'fv2', 'fc2', 'th4_o1',
            'th5_o12')


def regressor(data: np.ndarray, friction: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of one recording, A (2M, 11) b (2M,): both equations' rows at M samples.

    data: (N, 4) [t, q1, q2, voltage] [s, rad, rad, V] at a fixed rate. Without
    ``friction`` the friction columns are zero (the wrong key's mistake).
    """
    t, y1, y2, voltage = np.asarray(data, dtype=float).T
    dt = float(np.median(np.diff(t)))
    smooth = butter(2, SMOOTH_CUTOFF * 2.0 * dt)
    low = butter(4, FIT_CUTOFF * 2.0 * dt)
    q1, q2 = filtfilt(*smooth, y1), filtfilt(*smooth, y2)
    w1, w2 = np.gradient(q1, dt), np.gradient(q2, dt)
    held = np.concatenate([voltage[:1], 0.5 * (voltage[1:] + voltage[:-1])])

    def f(x: np.ndarray) -> np.ndarray:
        return filtfilt(*low, x)

    def df(x: np.ndarray) -> np.ndarray:
        return np.gradient(f(x), dt)

    c2, s2 = np.cos(q2), np.sin(q2)
    zero = np.zeros_like(t)
    on = 1.0 if friction else 0.0
    row1 = np.column_stack([
        df(w1), df(w1 + w2), df(c2 * (2.0 * w1 + w2)), G0 * f(np.cos(q1)),
        G0 * f(np.cos(q1 + q2)), on * f(w1), on * f(np.sign(w1)), zero, zero,
        -G0 * f(np.sin(q1)), -G0 * f(np.sin(q1 + q2))])
    row2 = np.column_stack([
        zero, df(w1 + w2), df(c2 * w1) + f(s2 * w1 * (w1 + w2)), zero,
        G0 * f(np.cos(q1 + q2)), zero, zero, on * f(w2), on * f(np.sign(w2)), zero,
        -G0 * f(np.sin(q1 + q2))])
    keep = slice(int(EDGE / dt), len(t) - int(EDGE / dt))
    return (np.vstack([row1[keep], row2[keep]]),
            np.concatenate([f(held)[keep], zero[keep]]))


def fit(recordings: Sequence[np.ndarray], friction: bool = True) -> dict[str, object]:
    """The submission (th1..th5, viscous, coulomb) fitted to ``recordings`` (each (N, 4)
    [t, q1, q2, voltage]); without ``friction`` its coefficients are left out of the fit
    and reported as 0."""
    rows = [regressor(r, friction) for r in recordings]
    a = np.vstack([r[0] for r in rows])
    b = np.concatenate([r[1] for r in rows])
    used = [i for i, name in enumerate(UNKNOWNS) if friction or name[0] != 'f']
    solution = np.zeros(len(UNKNOWNS))
    solution[used] = np.linalg.lstsq(a[:, used], b, rcond=None)[0]
    p = dict(zip(UNKNOWNS, (float(v) for v in solution), strict=True))
    return {**{k: p[k] for k in ('th1', 'th2', 'th3', 'th4', 'th5')},
            'viscous': [p['fv1'], p['fv2']], 'coulomb': [p['fc1'], p['fc2']]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('recordings', nargs='+', type=Path,
                        help='CSV files of t, q1, q2, voltage')
    parser.add_argument('-o', '--output', type=Path, required=True, help='the YAML to write')
    parser.add_argument('--no-friction', action='store_true',
                        help='leave friction out (the wrong key)')
    args = parser.parse_args(argv)
    try:
        data = [read_recording(p) for p in args.recordings]
    except (OSError, ValueError) as err:
        print(f'identify_fit: {err}', file=sys.stderr)
        return 2
    values = fit(data, friction=not args.no_friction)
    args.output.write_text(yaml.safe_dump(values, sort_keys=False), encoding='utf-8')
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
