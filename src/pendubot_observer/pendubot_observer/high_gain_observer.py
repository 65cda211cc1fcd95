"""High-gain observer of the Pendubot joint velocities (docs/design.md).

Per joint i, with y_i the measured angle and phi0 the nominal model acceleration
``D^-1(qhat) ([V, 0] - C(qhat, qdot_hat) qdot_hat - g(qhat))``::

    qhat_i'     = qdot_hat_i + (alpha1 / eps)   (y_i - qhat_i)
    qdot_hat_i' = phi0_i     + (alpha2 / eps^2) (y_i - qhat_i)

Discretisation. With eps = 8 ms and a 2 ms sample the observer is stiff
(dt / eps = 0.25), so its linear part is integrated exactly: over each sample interval
the measurement is interpolated linearly between the two encoder samples (first-order
hold), the model acceleration phi0 is held, and the closed-form solution follows from
the matrix exponential of an augmented system. phi0 is evaluated by a predictor-corrector
(Heun) pass: at the start of the interval, then at the predicted end, averaged. The
voltage used is the one actually applied over the interval (the ``effort[0]`` of the
encoder message), so a disturbance added to the command is seen by the observer.
"""

from __future__ import annotations

import math

import numpy as np

from pendubot_model.model import NOMINAL, PendubotParams, accelerations_of
from pendubot_model.portable_linalg import expm, scaled

DEFAULT_EPSILON = 0.008
DEFAULT_ALPHA = (2.0, 1.0)
#: Sample intervals whose exact map is kept; more distinct ones start the cache afresh.
MAX_CACHED_INTERVALS = 64


def observer_coefficients(dt: float, eps: float,
                          alpha: tuple[float, float] = DEFAULT_ALPHA) -> np.ndarray:
    """Exact one-interval map of the per-joint observer, (2, 5).

    Row r of the result gives the new (qhat, qdot_hat)[r] as a linear combination of
    (qhat, qdot_hat, y_start, (y_end - y_start) / dt, phi0) for an interval of dt [s].
    Computed with `portable_linalg.expm`, so the map has the same bits on any machine.
    """
    a1, a2 = alpha
    M = [[0.0] * 5 for _ in range(5)]
    M[0][0], M[0][1], M[0][2] = -a1 / eps, 1.0, a1 / eps
    M[1][0], M[1][2], M[1][4] = -a2 / eps ** 2, a2 / eps ** 2, 1.0
    M[2][3] = 1.0
    return np.array(expm(scaled(M, dt))[:2])


class HighGainObserver:
    """Estimates x = (q1, q1dot, q2, q2dot) [rad, rad/s] from encoder angles.

    params: nominal model used for phi0; epsilon: observer time scale [s] (> 0);
    alpha: (alpha1, alpha2) characteristic coefficients (double pole at -1/eps by default);
    max_gap: a sample gap longer than this [s] restarts the observer at the measurement.
    `step` is the per-sample path (the estimate as a tuple of floats), `update` the same
    as an array.
    """

    def __init__(self, params: PendubotParams = NOMINAL, epsilon: float = DEFAULT_EPSILON,
                 alpha: tuple[float, float] = DEFAULT_ALPHA, max_gap: float = 0.1) -> None:
        self.params = params
        self.alpha = (float(alpha[0]), float(alpha[1]))
        if not all(math.isfinite(a) and a > 0 for a in self.alpha):
            raise ValueError(f'alpha must be two positive numbers, got {alpha!r}')
        self.max_gap = max_gap
        self._coefficients: dict[float, tuple[float, ...]] = {}
        #: Each interval as it came [s] -> its map in _coefficients (whose key is the
        #: interval rounded; stamps a regular clock gives differ in their last bits).
        self._by_interval: dict[float, tuple[float, ...]] = {}
        self.epsilon = DEFAULT_EPSILON
        self.set_epsilon(epsilon)
        self.estimate: tuple[float, float, float, float] | None = None
        self._last_y = (0.0, 0.0)
        self._last_t: float | None = None

    @property
    def params(self) -> PendubotParams:
        """The nominal model of phi0 (replacing it rebinds `accelerations_of`)."""
        return self._params

    @params.setter
    def params(self, params: PendubotParams) -> None:
        self._params = params
        self._accelerations = accelerations_of(params)

    def set_epsilon(self, epsilon: float) -> None:
        """Change eps [s]; refuses a non-finite or non-positive value (state unchanged)."""
        if not (isinstance(epsilon, (int, float)) and math.isfinite(epsilon) and epsilon > 0):
            raise ValueError(f'epsilon must be a positive finite time in s, got {epsilon!r}')
        self.epsilon = float(epsilon)
        self._forget_maps()

    def _forget_maps(self) -> None:
        self._coefficients.clear()
        self._by_interval.clear()

    def _map(self, dt: float) -> tuple[float, ...]:
        coeffs = self._by_interval.get(dt)
        if coeffs is not None:
            return coeffs
        key = round(dt, 12)
        coeffs = self._coefficients.get(key)
        if coeffs is None:
            if len(self._coefficients) >= MAX_CACHED_INTERVALS:  # irregular stamps
                self._forget_maps()
            # as Python floats: the same doubles, and arithmetic on them is several times
            # cheaper than on numpy scalars (whose results would spread through the loop)
            coeffs = tuple(observer_coefficients(dt, self.epsilon, self.alpha).ravel().tolist())
            self._coefficients[key] = coeffs
        if len(self._by_interval) >= 16 * MAX_CACHED_INTERVALS:
            self._by_interval.clear()
        self._by_interval[dt] = coeffs
        return coeffs

    def reset(self, t: float, y: tuple[float, float],
              velocity: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Start at measurement y (2,) [rad] at time t [s] with a velocity guess (2,)."""
        return np.array(self._start(t, y, velocity))

    def _start(self, t: float, y: tuple[float, float],
               velocity: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float, float]:
        self.estimate = (float(y[0]), float(velocity[0]), float(y[1]), float(velocity[1]))
        self._last_y = (float(y[0]), float(y[1]))
        self._last_t = t
        return self.estimate

    def update(self, t: float, y: tuple[float, float], voltage: float) -> np.ndarray:
        """Advance to the sample at time t [s] with angles y (2,) [rad].

        voltage: the voltage [V] applied since the previous sample. Returns the estimate
        (4,) [q1, q1dot, q2, q2dot]. The first call (or one after a gap longer than
        max_gap) starts the observer at the measurement with zero velocity. Non-finite
        inputs or a time going backwards raise ValueError and leave the state unchanged.
        """
        return np.array(self.step(t, y, voltage))

    def step(self, t: float, y: tuple[float, float],
             voltage: float) -> tuple[float, float, float, float]:
        """`update`, returning the estimate (q1, q1dot, q2, q2dot) [rad, rad/s] as a tuple."""
        isfinite = math.isfinite
        y1, y2 = y[0], y[1]
        if not (isfinite(t) and isfinite(y1) and isfinite(y2) and isfinite(voltage)):
            raise ValueError(f'observer input must be finite: t={t!r}, y={y!r}, V={voltage!r}')
        estimate, last_t = self.estimate, self._last_t
        if estimate is None or last_t is None:
            return self._start(t, y)
        dt = t - last_t
        if dt < 0.0:
            raise ValueError(f'sample time went backwards: {t!r} after {last_t!r}')
        if dt == 0.0 or dt > self.max_gap:
            return self._start(t, y) if dt > 0.0 else estimate
        c0, c1, c2, c3, c4, c5, c6, c7, c8, c9 = self._map(dt)
        acc = self._accelerations
        q1, w1, q2, w2 = estimate
        y1s, y2s = self._last_y
        s1, s2 = (y1 - y1s) / dt, (y2 - y2s) / dt
        # Predictor: phi0 at the start of the interval.
        f1, f2 = acc(q1, w1, q2, w2, voltage)
        pq1 = c0 * q1 + c1 * w1 + c2 * y1s + c3 * s1 + c4 * f1
        pw1 = c5 * q1 + c6 * w1 + c7 * y1s + c8 * s1 + c9 * f1
        pq2 = c0 * q2 + c1 * w2 + c2 * y2s + c3 * s2 + c4 * f2
        pw2 = c5 * q2 + c6 * w2 + c7 * y2s + c8 * s2 + c9 * f2
        # Corrector: phi0 averaged with its value at the predicted end.
        g1, g2 = acc(pq1, pw1, pq2, pw2, voltage)
        f1, f2 = 0.5 * (f1 + g1), 0.5 * (f2 + g2)
        estimate = self.estimate = (
            c0 * q1 + c1 * w1 + c2 * y1s + c3 * s1 + c4 * f1,
            c5 * q1 + c6 * w1 + c7 * y1s + c8 * s1 + c9 * f1,
            c0 * q2 + c1 * w2 + c2 * y2s + c3 * s2 + c4 * f2,
            c5 * q2 + c6 * w2 + c7 * y2s + c8 * s2 + c9 * f2,
        )
        self._last_y = (float(y1), float(y2))
        self._last_t = t
        return estimate
