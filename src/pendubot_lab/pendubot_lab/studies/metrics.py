"""Step-response metrics of a balance run: pure numpy, no plotting, no ROS.

Every function takes time ``t`` [s], shape (N,), increasing, and a signal of the same
shape (an error in rad, a voltage in V). The definitions, applied after the catch t_c
(the first balance sample) to the error e = q - q_ref of a joint:

final value e_f
    mean of e over the last ``window`` seconds (5 s), never reaching back before t_c.
    ``steady-state error`` is e_f.
peak error
    max |e| over t >= t_c, about the target.
initial post-catch deviation d0
    e(t_c) - e_f: the step the balance law has to make.
overshoot
    the largest excursion of e beyond e_f on the far side from d0,
    max over t >= t_c of -(e - e_f) sign(d0), at least 0; also as a percentage of |d0|.
settling band and time
    band = ``band_fraction`` (2 %) of |d0|; the settling time is the time after t_c from
    which |e - e_f| <= band up to the end. It is ``None`` (not settled) when e leaves the
    band within the last ``window`` seconds: a run must show it stays inside.
oscillations
    crossings of e - e_f counted with hysteresis: a crossing is counted when the signal,
    having last been beyond +band, gets beyond -band (or the reverse); small chatter inside
    the band is not counted. Oscillations = crossings / 2 (half periods count as 0.5).
regulation time
    the time after t_c from which |e| <= ``reach_band`` (2 deg, about seven encoder counts,
    above the quantisation wander) about the *target* up to the end, None if never: how
    long the offset takes to go, which the 2 % settling time cannot show where the band is
    below the wander.
IAE
    integral of |e| over [t_c, end] (trapezoidal) [rad s], about the target, not e_f.
voltage RMS and peak
    of the command over [t_c, end] [V] (RMS about zero, peak = max |V|).
wander
    RMS of e - e_f over the final window: the noise floor of the steady state (here the
    wander of the true angle under quantised feedback), for judging the 2 % band.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

WINDOW = 5.0
BAND_FRACTION = 0.02
REACH_BAND = math.radians(2.0)


def _arrays(t: ArrayLike, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    if t.ndim != 1 or t.shape != x.shape or t.size == 0:
        raise ValueError(f't and signal must be 1-D of equal non-zero length: {t.shape} '
                         f'{x.shape}')
    return t, x


def _after(t: NDArray[np.float64], t0: float) -> NDArray[np.bool_]:
    mask = t >= t0 - 1e-12
    if not mask.any():
        raise ValueError(f'no sample at or after t0 = {t0!r} s (last {t[-1]!r} s)')
    return mask


def final_value(t: ArrayLike, e: ArrayLike, t0: float | None = None,
                window: float = WINDOW) -> float:
    """Mean of e over the last ``window`` seconds, not before t0 [s]."""
    t, e = _arrays(t, e)
    start = t[-1] - window if t0 is None else max(t[-1] - window, t0)
    return float(np.mean(e[_after(t, start)]))


def overshoot(t: ArrayLike, e: ArrayLike, t0: float, e_final: float) -> tuple[float, float]:
    """(overshoot in units of e, percent of |d0|) after t0; percent is nan if d0 = 0."""
    t, e = _arrays(t, e)
    seg = e[_after(t, t0)]
    d0 = seg[0] - e_final
    if d0 == 0.0:
        return float(max(np.max(np.abs(seg - e_final)), 0.0)), math.nan
    beyond = float(max(np.max(-(seg - e_final) * np.sign(d0)), 0.0))
    return beyond, 100.0 * beyond / abs(d0)


def settling_time(t: ArrayLike, e: ArrayLike, t0: float, e_final: float, band: float,
                  window: float = WINDOW) -> float | None:
    """Seconds after t0 from which |e - e_final| <= band to the end; None if not settled."""
    t, e = _arrays(t, e)
    mask = _after(t, t0)
    ts, dev = t[mask], np.abs(e[mask] - e_final)
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if ts[last] > ts[-1] - window:
        return None
    return float(ts[last + 1] - t0)


def hysteresis_crossings(x: ArrayLike, level: float, hysteresis: float) -> int:
    """Crossings of ``level`` that go from beyond +hysteresis to beyond -hysteresis (or back).

    ``hysteresis`` >= 0; with 0 every sign change of x - level counts (touching the level
    exactly is not a crossing).
    """
    x = np.asarray(x, dtype=float) - level
    if hysteresis < 0:
        raise ValueError(f'hysteresis must be >= 0, got {hysteresis!r}')
    state = np.zeros(x.shape, dtype=int)
    state[x > hysteresis] = 1
    state[x < -hysteresis] = -1
    sides = state[state != 0]
    return int(np.count_nonzero(np.diff(sides) != 0))


def oscillations(t: ArrayLike, e: ArrayLike, t0: float, e_final: float,
                 band: float) -> float:
    """Crossings of e_final with hysteresis ``band`` after t0, divided by 2."""
    t, e = _arrays(t, e)
    return hysteresis_crossings(e[_after(t, t0)], e_final, band) / 2.0


def iae(t: ArrayLike, e: ArrayLike, t0: float) -> float:
    """Integral of |e| dt over [t0, end] (trapezoidal), in units of e times seconds."""
    t, e = _arrays(t, e)
    mask = _after(t, t0)
    a, ts = np.abs(e[mask]), t[mask]
    return float(np.sum((a[1:] + a[:-1]) * np.diff(ts)) / 2.0)


def rms(x: ArrayLike) -> float:
    """Root mean square of x (about zero)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x)))


def step_std(x: ArrayLike) -> float:
    """Standard deviation (population, ddof 0) of the changes x[k+1] - x[k]; x: (N,), N >= 2."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f'step_std needs a 1-D signal of at least 2 samples: {x.shape}')
    return float(np.std(np.diff(x)))


def square_integral(t: ArrayLike, v: ArrayLike, t0: float) -> float:
    """Integral of v^T v dt over [t0, end] (trapezoidal); v: (N,) or (N, m), t: (N,) [s]."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    squared = (v * v).sum(axis=1) if v.ndim == 2 else v * v
    t, squared = _arrays(t, squared)
    mask = _after(t, t0)
    s, ts = squared[mask], t[mask]
    return float(np.sum((s[1:] + s[:-1]) * np.diff(ts)) / 2.0)


def effort_metrics(t: ArrayLike, voltage: ArrayLike, qdot: ArrayLike,
                   t0: float | None) -> dict[str, float | None]:
    """The effort over [t0, end], the measures of the double_pendulum benchmark:
    ``voltage_abs_integral_v_s``, the integral of |V| dt (trapezoidal) [V s];
    ``voltage_smoothness_v``, the standard deviation of the sample-to-sample change
    V[k+1] - V[k] [V] (0 for a constant or steadily ramping command, large for a
    chattering one); ``velocity_cost_rad2_s``, the integral of qdot^T qdot dt over both
    joints [rad^2/s].

    t: (N,) [s]; voltage: (N,) command [V]; qdot: (N, 2) joint velocities [rad/s];
    t0 None (never caught): every value None.
    """
    keys = ('voltage_abs_integral_v_s', 'voltage_smoothness_v', 'velocity_cost_rad2_s')
    if t0 is None:
        return dict.fromkeys(keys)
    t, voltage = _arrays(t, voltage)
    after = voltage[_after(t, t0)]
    return dict(zip(keys, (iae(t, voltage, t0),
                           step_std(after) if after.size > 1 else 0.0,
                           square_integral(t, qdot, t0)), strict=True))


def joint_metrics(t: ArrayLike, e: ArrayLike, t0: float, window: float = WINDOW,
                  band_fraction: float = BAND_FRACTION, reach_band: float = REACH_BAND,
                  ) -> dict[str, float | None]:
    """All step metrics of one joint's error e [rad] after the catch t0 [s].

    Keys (angles in deg, times in s after t0, IAE in rad s): ``ss_error_rad``,
    ``ss_error_deg``, ``peak_deg``, ``d0_deg``, ``overshoot_deg``, ``overshoot_pct``, ``band_deg``,
    ``settling_s`` (None: not settled), ``reach_s`` (regulation time, None: never),
    ``oscillations``, ``iae_rad_s``, ``wander_deg``.
    """
    t, e = _arrays(t, e)
    e_f = final_value(t, e, t0, window)
    d0 = float(e[_after(t, t0)][0] - e_f)
    band = band_fraction * abs(d0)
    over, over_pct = overshoot(t, e, t0, e_f)
    tail = _after(t, max(t[-1] - window, t0))
    return {
        'ss_error_rad': e_f,
        'ss_error_deg': math.degrees(e_f),
        'peak_deg': math.degrees(float(np.max(np.abs(e[_after(t, t0)])))),
        'd0_deg': math.degrees(d0),
        'overshoot_deg': math.degrees(over),
        'overshoot_pct': over_pct,
        'band_deg': math.degrees(band),
        'settling_s': settling_time(t, e, t0, e_f, band, window),
        'reach_s': settling_time(t, e, t0, 0.0, reach_band, window),
        'oscillations': oscillations(t, e, t0, e_f, band),
        'iae_rad_s': iae(t, e, t0),
        'wander_deg': math.degrees(rms(e[tail] - e_f)),
    }


def balance_metrics(t: ArrayLike, q1: ArrayLike, q2: ArrayLike, voltage: ArrayLike,
                    t_catch: float | None, q_ref: tuple[float, float],
                    window: float = WINDOW, band_fraction: float = BAND_FRACTION,
                    ) -> dict[str, float | None]:
    """Metrics of one run: ``catch_s``, ``q1_*`` and ``q2_*`` (see `joint_metrics`),
    ``voltage_rms_v`` and ``voltage_peak_v`` after the catch.

    t, q1, q2 [rad], voltage [V]: shape (N,); t_catch [s] or None (never caught: every
    other metric is None); q_ref: the target (q1, q2) [rad].
    """
    t, q1 = _arrays(t, q1)
    q2, voltage = np.asarray(q2, dtype=float), np.asarray(voltage, dtype=float)
    result: dict[str, float | None] = {'catch_s': t_catch}
    per_joint = {f'q{i}_{k}': None for i in (1, 2) for k in joint_metrics(
        [0.0, 1.0], [0.0, 0.0], 0.0)}
    if t_catch is None:
        return {**result, **per_joint, 'voltage_rms_v': None, 'voltage_peak_v': None}
    for i, (q, ref) in enumerate(((q1, q_ref[0]), (q2, q_ref[1])), start=1):
        for key, value in joint_metrics(t, q - ref, t_catch, window, band_fraction).items():
            result[f'q{i}_{key}'] = value
    v = voltage[_after(t, t_catch)]
    result['voltage_rms_v'] = rms(v)
    result['voltage_peak_v'] = float(np.max(np.abs(v)))
    return result



def score_terms(costs: Sequence[float | None], normalisers: Sequence[float],
                weights: Sequence[float] | None = None) -> list[float]:
    """The terms tanh(pi w_i c_i / n_i) of `composite_score`, one per cost of non-zero
    weight, in order: 0 for a cost of 0, about 0.66 at c_i = n_i / 4, 0.996 at n_i.

    costs c_i >= 0 (None or inf: unbounded, e.g. never within a band; its term is 1),
    normalisers n_i > 0 in the units of c_i, weights w_i >= 0 (default 1 each).
    """
    weights = [1.0] * len(costs) if weights is None else list(weights)
    if not len(costs) == len(normalisers) == len(weights):
        raise ValueError(f'costs, normalisers and weights must have equal lengths: '
                         f'{len(costs)}, {len(normalisers)}, {len(weights)}')
    if any(not n > 0.0 for n in normalisers) or any(not w >= 0.0 for w in weights):
        raise ValueError(f'normalisers must be > 0 and weights >= 0: {normalisers} {weights}')
    if any(c is not None and not c >= 0.0 for c in costs):
        raise ValueError(f'costs must be >= 0 (or None): {costs}')
    terms = [1.0 if c is None or math.isinf(c) else math.tanh(math.pi * w * c / n)
             for c, n, w in zip(costs, normalisers, weights, strict=True) if w != 0.0]
    if not terms:
        raise ValueError('a score needs at least one cost of non-zero weight')
    return terms


def composite_score(costs: Sequence[float | None], normalisers: Sequence[float],
                    weights: Sequence[float] | None = None, success: bool = True) -> float:
    """The double_pendulum benchmark's score (v2) of one run:
    ``success * (1 - mean_i tanh(pi w_i c_i / n_i))`` over the costs of non-zero weight
    (`score_terms`). 1: a run that costs nothing; 0: one that failed, or costs far beyond
    every n_i."""
    terms = score_terms(costs, normalisers, weights)
    return float(success) * (1.0 - sum(terms) / len(terms))
